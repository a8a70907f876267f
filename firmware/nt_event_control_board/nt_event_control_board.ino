// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The nt_event_control bridge's board: Arduino-FOC >= 2.3.3 (built and tested with 2.4.0),
// a BLDC motor in voltage-mode torque control, driven over Commander by the bridge.
//
// The command watchdog: every line the Commander hands to this sketch's commands (the motor
// letter 'M' and the watchdog letter 'W') feeds it.  When the motor is enabled and nothing has
// fed it for more than WATCHDOG_TIMEOUT_MS, loop() zeroes the target, calls motor.disable()
// (the driver's enable pin goes low: the motor coasts), sets voltage.q and voltage.d to 0 (the
// monitored voltage then says what is applied; disable() alone keeps the last value) and
// prints the line "WD:expired" once.
// Only an explicit "ME1" enables the motor again; a target line never does.
//   W    keep-alive (in machine-readable mode the Commander echoes the id: the line "W")
//   WT   the timeout, e.g. "WT100" (ms)
//   WS   "WS1" if the watchdog has disabled the motor since the last ME1, else "WS0"
//
// Build options (defaults are the deployed sketch; the package's tests build variants):
//   NTEC_CURRENT_SENSE       1: the inline current sense is linked (required by the bridge)
//   NTEC_SUPPLY_V            driver.voltage_power_supply in volts (default BUS_V)
//   NTEC_MONITOR_DOWNSAMPLE  motor.monitor_downsample after setup() (default 0: silent until MMD)
//   NTEC_WATCHDOG_TIMEOUT_MS WATCHDOG_TIMEOUT_MS (default 100)
//   NTEC_ZERO_ELECTRIC_ANGLE the alignment's result (its boot message "Zero elec. angle: ..."),
//                            sensor direction CW: initFOC() skips the sensor and current-sense
//                            alignment (Arduino-FOC's own options): a 2 s boot instead of 7.3 s
//   SIMPLEFOC_DISABLE_DEBUG  Arduino-FOC's own option: no boot messages

#include <SimpleFOC.h>                        // Arduino-FOC >= 2.3.3

#ifndef NTEC_CURRENT_SENSE
#define NTEC_CURRENT_SENSE 1
#endif
#ifndef NTEC_SUPPLY_V
#define NTEC_SUPPLY_V BUS_V
#endif
#ifndef NTEC_MONITOR_DOWNSAMPLE
#define NTEC_MONITOR_DOWNSAMPLE 0
#endif
#ifndef NTEC_WATCHDOG_TIMEOUT_MS
#define NTEC_WATCHDOG_TIMEOUT_MS 100
#endif

const float BUS_V = 24.0f;                     // = bus_voltage_v
const uint32_t LOOP_US = 50;                   // 20 kHz; sample_rate_hz = 1e6 / LOOP_US / monitor_downsample
const uint32_t WATCHDOG_TIMEOUT_MS = NTEC_WATCHDOG_TIMEOUT_MS;  // no line from the host for longer:
                                               // motor disabled
BLDCMotor motor(4);                            // pole pairs
BLDCDriver3PWM driver(PA8, PA9, PA10, PB10);   // with an enable pin: ME0 lets the motor coast
MagneticSensorSPI sensor(AS5047_SPI, PA4);
InlineCurrentSense current_sense(0.01f, 20.0f, A0, A1);   // required: i_q is measured; 10 mOhm x 20
                                               // on a 3.3 V ADC: +-8.25 A, over the rated 7 A
Commander command(Serial);                     // eol '\n' (line_ending)

uint32_t last_host_ms = 0;                     // when the host last fed the watchdog
bool watchdog_tripped = false;                 // the watchdog disabled the motor since ME1

void onMotor(char* cmd) {
  last_host_ms = millis();
  if (cmd[0] == 'E' && cmd[1] != '\n' && cmd[1] != '\r' && atof(&cmd[1]) != 0.0f) {
    watchdog_tripped = false;                  // ME1: the host enables again, explicitly
  }
  command.motor(&motor, cmd);
}

void onWatchdog(char* cmd) {
  last_host_ms = millis();
  if (command.verbose == VerboseMode::nothing) return;
  bool machine = command.verbose == VerboseMode::machine_readable;  // 'W' already printed
  if (cmd[0] == 'T') {
    Serial.print(machine ? "T" : "watchdog timeout ms: ");
    Serial.println(WATCHDOG_TIMEOUT_MS);
  } else if (cmd[0] == 'S') {
    Serial.print(machine ? "S" : "watchdog tripped: ");
    Serial.println(watchdog_tripped ? 1 : 0);
  } else if (machine) {
    Serial.println();                          // ends the Commander's "W": no line is glued to it
  }
}

void setup() {
  Serial.begin(921600);                        // = baud_rate
  motor.useMonitoring(Serial);                 // its boot messages tell the bridge of a reset
  sensor.init(); motor.linkSensor(&sensor);
  driver.voltage_power_supply = NTEC_SUPPLY_V; // default 12 V: on a 24 V bus every volt would be 2 V
  driver.voltage_limit = BUS_V;
  driver.init(); motor.linkDriver(&driver);
#if NTEC_CURRENT_SENSE
  current_sense.linkDriver(&driver);
#endif
  motor.foc_modulation = FOCModulationType::SpaceVectorPWM;  // linear up to BUS_V / sqrt(3)
  motor.voltage_limit = BUS_V / _SQRT3;        // 13.856 V, what plant and controller clip at (read back: MLU)
  motor.controller = MotionControlType::torque;          // the bridge also sends MC0
  motor.torque_controller = TorqueControlType::voltage;  // and MT0
  motor.monitor_downsample = NTEC_MONITOR_DOWNSAMPLE;    // 0: silent until the bridge sends MMD
  motor.voltage_sensor_align = 1.0f;           // alignment at 2.8 A (R = 0.36 Ohm); the default 3 V
                                               // drives 8.3 A, over the rating and the ADC's range
  motor.init();
#if NTEC_CURRENT_SENSE
  current_sense.init(); motor.linkCurrentSense(&current_sense);
#endif
#ifdef NTEC_ZERO_ELECTRIC_ANGLE
  motor.zero_electric_angle = NTEC_ZERO_ELECTRIC_ANGLE;
  motor.sensor_direction = Direction::CW;
  current_sense.skip_align = true;
#endif
  motor.initFOC();                             // 4-8 s of fixed delays (boot_timeout_s covers them)
  command.add('M', onMotor, "motor");          // 'M' = motor_letter
  command.add('W', onWatchdog, "watchdog");
  last_host_ms = millis();
}

void loop() {                                  // paced: one iteration every LOOP_US
  static uint32_t next_us = micros();
  while ((int32_t)(micros() - next_us) < 0) {}
  next_us += LOOP_US;                          // a late iteration is caught up: the mean rate stays exact
  motor.loopFOC(); motor.move(); motor.monitor(); command.run();
  if (motor.enabled && (uint32_t)(millis() - last_host_ms) > WATCHDOG_TIMEOUT_MS) {
    motor.target = 0;
    motor.disable();
    motor.voltage.q = 0; motor.voltage.d = 0;  // disable() keeps them: the monitoring shows 0 V
    watchdog_tripped = true;
    Serial.println("WD:expired");              // once: the motor is disabled now
  }
}
