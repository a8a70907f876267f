// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// Included after the sketch in its translation unit: what the host board reads of the
// sketch's objects (motor, driver, current_sense, command, watchdog_tripped) for its summary,
// and the sketch's own motor.disable() (the control line "disable").
#ifndef NTEC_SKETCH_GLUE_H
#define NTEC_SKETCH_GLUE_H

#include "host.h"

void host_sketch_state(HostSketchState* s) {
  s->enabled = motor.enabled;
  s->target = motor.target;
  s->voltage_q = motor.voltage.q;
  s->voltage_limit = motor.voltage_limit;
  s->modulation = (int)motor.foc_modulation;
  s->monitor_downsample = (int)motor.monitor_downsample;
  s->velocity_lpf_tf = motor.LPF_velocity.Tf;
  s->current_lpf_tf = motor.LPF_current_q.Tf;
  s->verbose = (int)command.verbose;
  s->watchdog_tripped = watchdog_tripped ? 1 : 0;
  s->enable_pin = driver.enableA_pin;
  s->cs_pin_a = current_sense.pinA;
  s->cs_pin_b = current_sense.pinB;
  s->cs_pin_c = current_sense.pinC;
}

void host_sketch_disable() { motor.disable(); }

int host_watchdog_tripped() { return watchdog_tripped ? 1 : 0; }  // read after every loop()

int host_watchdog_timeout_ms() {  // the sketch's WATCHDOG_TIMEOUT_MS; -1: a sketch without one
#ifdef NTEC_WATCHDOG_TIMEOUT_MS
  return (int)(NTEC_WATCHDOG_TIMEOUT_MS);
#else
  return -1;
#endif
}

#endif
