// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// Test-only: the board's sketch without any of its settings, so the firmware's own defaults
// run (defaults.h, FOCMotor.h: 12 V supply and voltage limit, sine PWM, velocity control,
// monitoring of target, voltage_q, velocity, angle every 100 calls), with the paced loop.  No
// watchdog (watchdog_tripped only for the host's summary).
#include <SimpleFOC.h>

const uint32_t LOOP_US = 50;
BLDCMotor motor(4);
BLDCDriver3PWM driver(PA8, PA9, PA10, PB10);
MagneticSensorSPI sensor(AS5047_SPI, PA4);
InlineCurrentSense current_sense(0.01f, 20.0f, A0, A1);
Commander command(Serial);
bool watchdog_tripped = false;

void onMotor(char* cmd) { command.motor(&motor, cmd); }

void setup() {
  Serial.begin(921600);
  motor.useMonitoring(Serial);
  sensor.init(); motor.linkSensor(&sensor);
  driver.init(); motor.linkDriver(&driver);
  current_sense.linkDriver(&driver);
  motor.voltage_sensor_align = 1.0f;  // the motor's rating (see the package's sketch)
  motor.init();
  current_sense.init(); motor.linkCurrentSense(&current_sense);
  motor.initFOC();
  command.add('M', onMotor, "motor");
}

void loop() {
  static uint32_t next_us = micros();
  while ((int32_t)(micros() - next_us) < 0) {}
  next_us += LOOP_US;
  motor.loopFOC(); motor.move(); motor.monitor(); command.run();
}
