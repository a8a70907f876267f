// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The host board around the firmware: its clock, the motor on the driver's outputs, the
// serial port, and what the sketch's translation unit tells the host about its objects.
//
// The clock.  The firmware's time (micros, millis) is the board's own: every call to
// micros()/millis() costs HOST_CALL_NS, a call right after another one (a loop waiting for a
// deadline) moves on to the next microsecond, delay()/delayMicroseconds() add their time.  That
// time is held to CLOCK_MONOTONIC: when the board is more than HOST_BATCH_NS ahead of the wall
// clock it sleeps until the wall clock has caught up, so it runs at real time in batches of
// about a millisecond (as the simulated board does) without a busy loop.  A board that fell
// behind (its process starved, which an MCU never is) runs without sleeping until it has caught
// up, so the firmware's clock loses no time: a watchdog due in a starved stretch trips at its
// instant on the board's clock, late only in when the host ran it; the serial bytes that came
// meanwhile reach the firmware at their arrival on the board's clock.  Only a board more than
// HOST_BACKLOG_NS behind (stopped, not starved) skips ahead, counted.
#ifndef NTEC_HOST_H
#define NTEC_HOST_H

#include <stddef.h>
#include <stdint.h>

const int64_t HOST_CALL_NS = 100;           // one micros()/millis() call
const int64_t HOST_BATCH_NS = 1000000;      // 1 ms
const int64_t HOST_BACKLOG_NS = 1000000000;  // 1 s

int64_t host_now_ns();                      // the board's time since power-up
void host_advance_ns(int64_t ns);           // the board's time moves on (and is held to the wall)
void host_poll_io();                        // serial input into the UART ring, control input

// the operating side's services to the Arduino side (host_board.cpp)
void host_hardware_access();                // any access but a clock read
int host_time_call();                       // a clock read: how many in a row
void host_set_pin(int pin, bool high);
int host_cs_phase(int pin);                 // the phase a current-sense ADC pin measures
int host_delay_ns(int64_t ns);              // the firmware is held (delay)
int host_rx_available();
int host_rx_peek();
int host_rx_read();
void host_tx(const uint8_t* data, size_t size);

// the motor model (host_motor.cpp), on the board's time
void motor_model_set_duty(float a, float b, float c);
void motor_model_set_enable(bool high);
float motor_model_sensor_angle();           // rad, mechanical, as the sensor sees it
float motor_model_phase_current(int phase); // A, 0 = a, 1 = b, 2 = c

// what the sketch's translation unit reports (sketch_glue.h)
struct HostSketchState {
  int enabled;
  float target;
  float voltage_q;
  float voltage_limit;
  int modulation;
  int monitor_downsample;
  float velocity_lpf_tf;
  float current_lpf_tf;
  int verbose;
  int watchdog_tripped;
  int enable_pin;
  int cs_pin_a, cs_pin_b, cs_pin_c;
};
void host_sketch_state(HostSketchState* out);
void host_sketch_disable();                 // the sketch's own protection: motor.disable()
int host_watchdog_tripped();                // the sketch's watchdog_tripped flag
int host_watchdog_timeout_ms();             // its WATCHDOG_TIMEOUT_MS (-1: none)

#endif
