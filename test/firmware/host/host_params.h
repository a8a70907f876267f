// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The host board's settings (command line, see host_board.cpp) and its motor model's state.
#ifndef NTEC_HOST_PARAMS_H
#define NTEC_HOST_PARAMS_H

#include <stdint.h>
#include <string>
#include <vector>

struct HostParams {
  // the motor (the params file's motor data)
  double R = 0.36, L = 2.0e-4, psi = 0.0064, J = 7.066e-6, B = 2.637e-6;
  int pole_pairs = 4;
  double bus_v = 24.0;
  std::vector<double> load_times_s, load_torque_nm;  // from the first ME<non-zero>
  bool load_started = false;
  int64_t load_start_ns = 0;  // board time of the first ME<non-zero> (may be < 0 after a reset)
  double current_noise_a = 0.05;  // A rms on each phase's ADC reading
  double shunt_ohm = 0.01, amp_gain = 50.0;  // the board's inline current sense
  double sensor_offset_rad = 0.7;  // the sensor's mounting angle
  unsigned seed = 0;
  // the board
  bool driver_fault = false;  // the driver's own protection shut the outputs (latched)
  bool reset_on_open = false;  // DTR auto-reset
  int rx_buffer_bytes = 64;  // the UART's receive ring (0: unlimited)
  std::string link, log_path;
};

HostParams& host_params();

void motor_model_init(double theta, double w);
void motor_model_state(double* theta, double* w, double* i_q, double* i_d, double* u_q);
bool motor_model_driven();
float motor_model_adc_volts(int phase);

#endif
