// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The Arduino side of the host board: the core's pin and time functions on the board's clock
// (host.h), Arduino-FOC's hardware-specific hooks (3-PWM driver, inline current sense ADC) on
// the motor model, the SPI bus with the magnetic sensor, and Serial on the pseudo-terminal.
#include <math.h>
#include <string.h>

#include "Arduino.h"
#include "SPI.h"
#include "current_sense/hardware_api.h"
#include "drivers/hardware_api.h"
#include "host.h"
#include "host_params.h"

namespace {
int pins[HOST_PIN_COUNT];
}

// ---- Arduino core ----------------------------------------------------------------------------------
unsigned long micros(void) {
  if (host_time_call() > 8) {  // waiting for a deadline: on to the next microsecond
    host_advance_ns(1000 - host_now_ns() % 1000);
  } else {
    host_advance_ns(HOST_CALL_NS);
  }
  return (unsigned long)(uint32_t)(host_now_ns() / 1000);  // a 32-bit MCU's micros()
}

unsigned long millis(void) {
  micros();
  return (unsigned long)(uint32_t)(host_now_ns() / 1000000);
}

void delay(unsigned long ms) {
  host_hardware_access();
  host_delay_ns((int64_t)ms * 1000000);
}

void delayMicroseconds(unsigned int us) {
  host_hardware_access();
  host_advance_ns((int64_t)us * 1000);
}

void pinMode(pin_size_t, PinMode) { host_hardware_access(); }

void digitalWrite(pin_size_t pin, PinStatus status) {
  host_hardware_access();
  if (pin < HOST_PIN_COUNT) pins[pin] = status;
  host_set_pin((int)pin, status == HIGH);
}

PinStatus digitalRead(pin_size_t pin) {
  host_hardware_access();
  return pin < HOST_PIN_COUNT && pins[pin] ? HIGH : LOW;
}

int analogRead(pin_size_t) {
  host_hardware_access();
  return 0;
}

void analogWrite(pin_size_t, int) { host_hardware_access(); }

void attachInterrupt(pin_size_t, voidFuncPtr, PinStatus) {}
void detachInterrupt(pin_size_t) {}

// ---- Arduino-FOC's hardware-specific hooks -------------------------------------------------------
void* _configure3PWM(long pwm_frequency, const int pinA, const int pinB, const int pinC) {
  host_hardware_access();
  return new GenericDriverParams{{pinA, pinB, pinC}, pwm_frequency, 0.0f};
}

void _writeDutyCycle3PWM(float dc_a, float dc_b, float dc_c, void*) {
  host_hardware_access();
  motor_model_set_duty(dc_a, dc_b, dc_c);
}

void* _configureADCInline(const void*, const int pinA, const int pinB, const int pinC) {
  host_hardware_access();
  return new GenericCurrentSenseParams{{pinA, pinB, pinC}, 3.3f / 4096.0f};
}

float _readADCVoltageInline(const int pin, const void*) {
  host_hardware_access();
  return motor_model_adc_volts(host_cs_phase(pin));
}

// ---- SPI: the magnetic sensor ------------------------------------------------------------------
HostSPI SPI;

uint16_t HostSPI::transfer16(uint16_t) {
  host_hardware_access();
  uint16_t count = (uint16_t)(motor_model_sensor_angle() / (2 * M_PI) * 16384.0) & 0x3FFF;
  return count;
}

void HostSPI::transfer(void* buf, size_t count) {
  host_hardware_access();
  memset(buf, 0, count);
}

// ---- Serial --------------------------------------------------------------------------------------
HostSerial Serial;

void HostSerial::begin(unsigned long) { host_hardware_access(); }
void HostSerial::begin(unsigned long, uint16_t) { host_hardware_access(); }

int HostSerial::available(void) {
  host_hardware_access();
  return host_rx_available();
}

int HostSerial::peek(void) {
  host_hardware_access();
  return host_rx_peek();
}

int HostSerial::read(void) {
  host_hardware_access();
  return host_rx_read();
}

size_t HostSerial::write(uint8_t c) {
  host_hardware_access();
  host_tx(&c, 1);
  return 1;
}

size_t HostSerial::write(const uint8_t* buffer, size_t size) {
  host_hardware_access();
  host_tx(buffer, size);
  return size;
}

