// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The PMSM on the driver's outputs, integrated on the board's time (host.h) whenever the
// firmware touches the hardware: a surface-magnet machine in the rotor's dq frame (L_d = L_q):
//   L di_d/dt = u_d - R i_d + w_e L i_q
//   L di_q/dt = u_q - R i_q - w_e (L i_d + psi)
//   J dw/dt   = 1.5 p psi i_q - B w - T_load,   dtheta/dt = w,   w_e = p w
// u_d, u_q: the phase voltages (duty x bus voltage, Clarke and Park on the electrical angle).
// With the driver's enable pin low (or its own fault latched) the phases float: the currents
// are 0 and the rotor coasts (the back-EMF stays below the bus voltage at the speeds tested).
// The sensor sees the mechanical angle plus a mounting offset; the inline current sense's ADC
// sees 1.65 V + i x shunt x gain, with white noise and 12-bit steps of 3.3 V.
#include <math.h>
#include <stdio.h>
#include <unistd.h>

#include <cmath>
#include <random>
#include <vector>

#include "host.h"
#include "host_params.h"

namespace {

const double SQRT3 = 1.7320508075688772;
const double STEP_NS = 2000;  // integration step: 2 us (L / R = 0.56 ms for the shipped motor)

struct Model {
  double i_d = 0, i_q = 0, w = 0, theta = 0;
  double duty[3] = {0, 0, 0};
  bool enable = false;
  int64_t t_ns = 0;  // board time the state is at
  double u_d = 0, u_q = 0;
} m;

std::mt19937 rng(0);
std::normal_distribution<double> gauss(0.0, 1.0);

double load_torque(int64_t t_ns) {
  const HostParams& p = host_params();
  if (!p.load_started) return 0.0;
  double t = (t_ns - p.load_start_ns) * 1e-9;
  double torque = 0.0;
  for (size_t i = 0; i < p.load_times_s.size(); i++)
    if (t >= p.load_times_s[i]) torque = p.load_torque_nm[i];
  return torque;
}

void step(double h, int64_t t_ns) {
  const HostParams& p = host_params();
  double th_e = p.pole_pairs * m.theta;
  double c = cos(th_e), s = sin(th_e);
  double w_e = p.pole_pairs * m.w;
  bool driven = m.enable && !p.driver_fault;
  if (driven) {
    double va = m.duty[0] * p.bus_v, vb = m.duty[1] * p.bus_v, vc = m.duty[2] * p.bus_v;
    double v_al = (2.0 / 3.0) * (va - 0.5 * vb - 0.5 * vc);
    double v_be = (vb - vc) / SQRT3;
    m.u_d = v_al * c + v_be * s;
    m.u_q = -v_al * s + v_be * c;
    double di_d = (m.u_d - p.R * m.i_d + w_e * p.L * m.i_q) / p.L;
    double di_q = (m.u_q - p.R * m.i_q - w_e * (p.L * m.i_d + p.psi)) / p.L;
    m.i_d += h * di_d;
    m.i_q += h * di_q;
  } else {
    m.u_d = m.u_q = 0;
    m.i_d = m.i_q = 0;
  }
  double torque = 1.5 * p.pole_pairs * p.psi * m.i_q;
  double dw = (torque - p.B * m.w - load_torque(t_ns)) / p.J;
  m.theta += h * m.w;
  m.w += h * dw;
}

void advance() {
  int64_t now = host_now_ns();
  if (now <= m.t_ns) return;
  while (m.t_ns < now) {
    int64_t d = now - m.t_ns;
    if (d > STEP_NS) d = STEP_NS;
    step(d * 1e-9, m.t_ns);
    m.t_ns += d;
  }
  if (!std::isfinite(m.w) || !std::isfinite(m.i_q) || !std::isfinite(m.i_d)) {
    fprintf(stderr, "error: the motor model diverged (speed %g rad/s): a load torque that "
                    "spins the unpowered motor up, or an integration step too long\n", m.w);
    _exit(4);
  }
}

}  // namespace

void motor_model_init(double theta, double w) {
  m.theta = theta;
  m.w = w;
  rng.seed(host_params().seed);
}

void motor_model_state(double* theta, double* w, double* i_q, double* i_d, double* u_q) {
  advance();
  *theta = m.theta;
  *w = m.w;
  *i_q = m.i_q;
  *i_d = m.i_d;
  *u_q = m.u_q;
}

void motor_model_set_duty(float a, float b, float c) {
  advance();
  m.duty[0] = a;
  m.duty[1] = b;
  m.duty[2] = c;
}

void motor_model_set_enable(bool high) {
  advance();
  m.enable = high;
}

bool motor_model_driven() { return m.enable && !host_params().driver_fault; }

float motor_model_sensor_angle() {
  advance();
  double a = fmod(m.theta + host_params().sensor_offset_rad, 2 * M_PI);
  return (float)(a < 0 ? a + 2 * M_PI : a);
}

float motor_model_phase_current(int phase) {
  advance();
  double th_e = host_params().pole_pairs * m.theta;
  double c = cos(th_e), s = sin(th_e);
  double i_al = m.i_d * c - m.i_q * s;
  double i_be = m.i_d * s + m.i_q * c;
  double ia = i_al, ib = -0.5 * i_al + 0.5 * SQRT3 * i_be;
  double i = phase == 0 ? ia : phase == 1 ? ib : -ia - ib;
  return (float)i;
}

float motor_model_adc_volts(int phase) {
  const HostParams& p = host_params();
  double i = motor_model_phase_current(phase) + p.current_noise_a * gauss(rng);
  double v = 1.65 + i * p.shunt_ohm * p.amp_gain;
  const double lsb = 3.3 / 4096.0;
  v = floor(v / lsb) * lsb;
  if (v < 0) v = 0;
  if (v > 3.3) v = 3.3;
  return (float)v;
}
