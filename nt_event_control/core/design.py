# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

r"""
The controller's design for a motor's data: the rule the shipped files follow, as code.

``config/pmsm.yaml`` and ``config/simplefoc.yaml`` carry one design, for Table 1's motor.  Read
against the motor data, it is this rule (:func:`design`), which gives back those files' values
for Table 1 and scales with the motor otherwise:

* **observers** (eq. 4): the paper's h_1 = [14, 5, 2], l_1 = 4500 rad/s and h_2 = [7, 4],
  l_2 = 3500 rad/s.  They act on the model's own coordinates (the model's f and input gain b are
  in the observer), so they do not depend on the motor; they depend on the sample rate: the
  shipped values are stable down to 2 kHz, so below it l is scaled by f_s / 2000 Hz.  If the
  sampled loop (:func:`sampled_loop_radius`) is not stable with them, both l are reduced by
  20 % at a time (at most 10 times) until it is.
* **L, K, P**: the paper's L = 3, K = [2.5, 3]; P the solution of A^T P + P A = -I (eq. 15,
  checked by :func:`~.build.build_law`, as the controller node does at start).  The law cancels
  f and b, so the closed loop in eta (eq. 14) is the motor's no longer.
* **epsilon** (eq. 11): the tanh's argument is ~ P_{2,2} e_2 / (epsilon L^2) with e_2 in
  x_2's units, rad/s^2 per ampere of current error: k_t / J.  The shipped 300 keeps it out of
  the relay regime for Table 1 (rated current's x_2 = k_t I_rated / J = 25,362 rad/s^2); the rule
  keeps the same ratio: epsilon = 300 x (k_t I_rated / J) / 25,362 rad/s^2.
* **thresholds** (eq. 12): m and m_bar in volts, in units of the rated resistive drop
  R_s I_rated (the voltage a current error of I_rated needs at standstill): the shipped
  m_bar = 1.2 V is 0.476 R_s I_rated for Table 1 (2.52 V), the paper's m in {0.2, 0.4, 0.8} V are
  0.08, 0.16, 0.32 R_s I_rated: every threshold is the shipped one x R_s I_rated / 2.52 V (the
  sweep's grid {0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8} V for Table 1, m_bar above all of it, as eq. 12
  needs).
* **current limit**: the rated current (as ``config/simplefoc.yaml``); it needs
  R_s I_limit > m, which every m of the grid meets (0.32 < 1).  **Voltage limit**: V_dc / sqrt(3)
  (space-vector modulation; the model's u_limit, not a parameter of its own).
* **scenario** of the checks and of the file (as ``config/simplefoc.yaml``, relative to the
  ratings): a speed step from 12.2 % to 29.2 % of the rated speed and a load step of 50.2 % of the
  rated torque k_t I_rated.

:func:`check_design` then runs the checks the nodes run at start (Hurwitz h and K, P against
eq. 15: by building the observer bank and the law through :mod:`.build`) and
:func:`sampled_loop_radius`: the spectral radius of the linearized closed loop at the sample rate
(plant ZOH, observer ZOH with its one-sample input delay, the law with tanh'(0), m = 0), which
must be below 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field
import math

import numpy as np

from .pmsm import PMSMParameters


TABLE1 = PMSMParameters()
OBSERVER_GAINS_1, OBSERVER_BANDWIDTH_1 = (14.0, 5.0, 2.0), 4500.0
OBSERVER_GAINS_2, OBSERVER_BANDWIDTH_2 = (7.0, 4.0), 3500.0
OBSERVER_MIN_RATE_HZ = 2000.0
HIGH_GAIN_L, GAIN_K = 3.0, (2.5, 3.0)
EPSILON_TABLE1 = 300.0
M_BAR_TABLE1 = 1.2
M_GRID_TABLE1 = (0.0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8)  # V for Table 1; x R_s I_rated / 2.52 V
M_TABLE1 = 0.2
REFERENCE_SHARES = (500.0 / 4107.0, 1200.0 / 4107.0)  # of the rated speed
LOAD_SHARE = 0.09 / (0.0256 * 7.0)  # of the rated torque
SCENARIO_TIMES = {'reference_times_s': [0.0, 8.0], 'load_times_s': [0.0, 10.0], 'duration_s': 12.0}


def rated_x2(pm: PMSMParameters) -> float:
    """k_t I_rated / J [rad/s^2]: x_2 of eq. (31) at the rated current."""
    return pm.torque_constant * pm.rated_current_a / pm.rotor_inertia_kgm2


def resistive_drop(pm: PMSMParameters) -> float:
    """R_s I_rated [V]: the unit of the thresholds."""
    return pm.stator_resistance_ohm * pm.rated_current_a


@dataclass
class Design:
    """The design's parameters (names as in the params files) and what was checked."""

    params: dict
    m_grid: list
    voltage_limit_v: float
    sampled_loop_radius: float | None = None
    p_check: str = ''
    notes: list = field(default_factory=list)


def motor_params(pm: PMSMParameters) -> dict:
    """Return the ``/**`` motor entries of a params file for a motor."""
    return {k: float(getattr(pm, k)) for k in PMSMParameters.__dataclass_fields__}


def scenario(pm: PMSMParameters) -> dict:
    """Return the speed and load steps of the checks and of the file (module docstring)."""

    def rpm(share):
        return float(round(share * pm.rated_speed_rpm / 10.0) * 10.0)

    lo, hi = (rpm(s) for s in REFERENCE_SHARES)
    load = float(f'{LOAD_SHARE * pm.torque_constant * pm.rated_current_a:.3g}')
    return {
        'initial_speed_rpm': lo,
        'reference_speed_rpm': [lo, hi],
        'reference_times_s': list(SCENARIO_TIMES['reference_times_s']),
        'load_times_s': list(SCENARIO_TIMES['load_times_s']),
        'load_torque_nm': [0.0, load],
        'duration_s': SCENARIO_TIMES['duration_s'],
    }


def design(pm: PMSMParameters, sample_rate_hz: float, m: float | None = None) -> Design:
    """
    Return the design for a motor at a sample rate (module docstring), checked.

    ``m``: the trigger threshold [V] (None: 0.2 V x R_s I_rated / 2.52 V, the shipped 0.2 V for
    Table 1; the identification chooses it with the sweep afterwards).
    """
    fs = float(sample_rate_hz)
    unit = resistive_drop(pm)
    scale = min(1.0, fs / OBSERVER_MIN_RATE_HZ)
    m_bar = float(f'{M_BAR_TABLE1 / resistive_drop(TABLE1) * unit:.3g}')
    ratio = unit / resistive_drop(TABLE1)
    grid = [float(f'{v * ratio:.2g}') for v in M_GRID_TABLE1]
    params = {
        'sample_rate_hz': fs,
        'observer_gains_1': list(OBSERVER_GAINS_1),
        'observer_bandwidth_1': OBSERVER_BANDWIDTH_1 * scale,
        'observer_gains_2': list(OBSERVER_GAINS_2),
        'observer_bandwidth_2': OBSERVER_BANDWIDTH_2 * scale,
        'controller_type': 'nonrecursive',
        'high_gain_L': HIGH_GAIN_L,
        'gain_K': list(GAIN_K),
        'epsilon': float(f'{EPSILON_TABLE1 * rated_x2(pm) / rated_x2(TABLE1):.3g}'),
        'm': float(f'{M_TABLE1 * ratio:.2g}') if m is None else float(m),
        'm_bar': m_bar,
        'current_limit_a': float(pm.rated_current_a),
    }
    d = Design(params, grid, pm.voltage_limit_v)
    for attempt in range(11):
        radius, report = check_design(pm, params)
        d.sampled_loop_radius, d.p_check = radius, report
        if radius < 1.0:
            break
        if attempt == 10:
            d.notes.append(f'the sampled loop is not stable (spectral radius {radius:.4f})')
            break
        for key in ('observer_bandwidth_1', 'observer_bandwidth_2'):
            params[key] = 0.8 * params[key]
        d.notes.append(
            f'observer bandwidths reduced by 20 % (sampled loop spectral radius {radius:.4f})'
        )
    return d


def full_params(pm: PMSMParameters, design_params: dict, extra: dict | None = None) -> dict:
    """Return a resolved parameter dict (defaults + motor + scenario + design + ``extra``)."""
    from .params import resolve  # noqa: PLC0415

    sc = scenario(pm)
    over = {'model': 'pmsm', **motor_params(pm), **sc, **design_params}
    over.update(extra or {})
    return resolve({}, over)


def check_design(pm: PMSMParameters, design_params: dict) -> tuple[float, str]:
    """
    Run the start-up checks of the nodes and the sampled-loop check; (radius, P report).

    Building the observer bank and the law through :mod:`.build` runs the same checks the
    observer and controller nodes run at start (ParameterError on a failure).
    """
    from .build import build_law  # noqa: PLC0415
    from .build import build_model  # noqa: PLC0415
    from .build import build_observer  # noqa: PLC0415

    params = full_params(pm, design_params)
    model = build_model(params)
    bank = build_observer(params, model, compiled=False)
    law = build_law(params, model)
    return sampled_loop_radius(pm, params, model, bank, law), law.p_check.report()


def sampled_loop_radius(pm: PMSMParameters, params, model, bank, law) -> float:
    """
    Spectral radius of the linearized closed loop at the sample rate (m = 0, no limits).

    State (omega, i_q, observer states): the plant advances with the exact ZOH, the observer
    with its ZOH and the inputs of the sample before (as :mod:`.simulator` runs them), the law
    of eq. (11) with tanh linearized at 0 (slope 1) and the steady states of eq. (8-9); the
    law's and the model's functions are differentiated numerically around the equilibrium at
    the scenario's upper speed.
    """
    from .identification import continuous_model  # noqa: PLC0415
    from .observer import zoh_discretize  # noqa: PLC0415
    from .pmsm import OBSERVER_EXO  # noqa: PLC0415
    from .steady_state import SteadyState  # noqa: PLC0415

    dt = 1.0 / params['sample_rate_hz']
    theta = (
        pm.stator_resistance_ohm,
        pm.stator_inductance_h,
        pm.torque_constant,
        pm.rotor_inertia_kgm2,
        pm.viscous_damping_nms_per_rad,
    )
    a, b = continuous_model(theta)
    phi, gam = zoh_discretize(a, b, dt)
    steady = SteadyState(model)
    w_ref = params['reference_speed_rpm'][-1] * math.pi / 30.0
    n_obs = [o.order for o in bank.observers]
    size_z = sum(n_obs)
    n_state = 2 + size_z

    def estimates(z):
        out, off = [], 0
        for r in n_obs:
            lo = off + 1
            hi = off + r
            out.extend(z[lo:hi])
            off += r
        return out

    def control(y):
        w, i = y[0], y[1]
        x = pm.state(w, i, w_ref)
        xs = steady.values((0.0,) * (model.n + 1), estimates(y[2:]), (w_ref,))
        return law.w(x, xs)

    def observer_next(y, u):
        w, i = y[0], y[1]
        x0 = pm.state(w, i, 0.0)
        f = model.f_values(x0, OBSERVER_EXO)
        inputs = [(x0[1] + f[0], x0[0]), (model.input_gain * u + f[1], x0[1])]
        out, off = [], 0
        for o, (v, xi) in zip(bank.observers, inputs):
            lo, hi = 2 + off, 2 + off + o.order
            z = np.asarray(y[lo:hi])
            out.extend(o.ad @ z + o.bd @ np.array([v, xi]))
            off += o.order
        return out

    def step(y):
        u = control(y)
        s = phi @ np.array(y[:2]) + gam @ np.array([u, 0.0])
        return np.concatenate([s, observer_next(y, u)])

    # equilibrium: speed at the reference, i_q balancing friction, observer at rest on it
    i0 = pm.viscous_damping_nms_per_rad * w_ref / pm.torque_constant
    x0 = pm.state(w_ref, i0, 0.0)
    y0 = [w_ref, i0]
    for o, xi in zip(bank.observers, x0):
        y0 += [xi] + [0.0] * (o.order - 1)
    y0 = np.array(y0)
    scales = np.abs(y0) + 1.0
    jac = np.zeros((n_state, n_state))
    for c in range(n_state):
        h = 1e-3 * scales[c]
        yp, ym = y0.copy(), y0.copy()
        yp[c] += h
        ym[c] -= h
        jac[:, c] = (step(yp) - step(ym)) / (2.0 * h)
    return float(np.max(np.abs(np.linalg.eigvals(jac))))


def closed_loop_figures(
    design_pm: PMSMParameters,
    design_params: dict,
    plant_pm: PMSMParameters | None = None,
    extra: dict | None = None,
) -> dict:
    """
    Simulate the scenario with a design on a plant; return metrics, rise time and overshoot.

    ``design_pm`` is the motor observer and controller use, ``plant_pm`` the plant's (None:
    the same); the figures are the offline metrics plus the speed step's
    ``rise_time_s`` (10 % -> 90 %) and ``overshoot_pct``.

    ``extra``: parameters over the scenario and design (the noise, a common scenario).
    """
    from dataclasses import replace  # noqa: PLC0415

    from .build import build_plant  # noqa: PLC0415
    from .metrics import summarize  # noqa: PLC0415
    from .simulator import build_loop  # noqa: PLC0415
    from .simulator import simulate  # noqa: PLC0415

    params = full_params(design_pm, design_params, extra)
    loop = build_loop(params)
    if plant_pm is not None:
        true = full_params(plant_pm, design_params, extra)
        loop = replace(loop, plant=build_plant(true))
    trace = simulate(params, loop=loop)
    out = summarize(trace, params['metrics_transient_s'], params['metrics_recovery_band_rpm'])
    out.update(step_response(trace, params))
    out['updates_per_s'] = out['triggers'] / (trace.t[-1] + trace.meta['dt'])
    return out


def step_response(trace, params) -> dict:
    """Rise time (10 -> 90 %) and overshoot of the speed step (true speed), before any load."""
    t = trace.t
    speed = trace.signals['speed_rpm']
    lo, hi = params['reference_speed_rpm'][0], params['reference_speed_rpm'][-1]
    t_step = params['reference_times_s'][-1]
    loads = [
        c for c, v in zip(params['load_times_s'], params['load_torque_nm']) if v and c > t_step
    ]
    t_end = loads[0] if loads else t[-1]
    win = (t >= t_step) & (t < t_end)
    w, tw = speed[win], t[win]
    span = hi - lo
    out = {'rise_time_s': None, 'overshoot_pct': None}
    if w.size == 0 or span == 0:
        return out
    rel = (w - lo) / span
    above10 = np.nonzero(rel >= 0.1)[0]
    above90 = np.nonzero(rel >= 0.9)[0]
    if above10.size and above90.size:
        out['rise_time_s'] = float(tw[above90[0]] - tw[above10[0]])
    out['overshoot_pct'] = float(max(0.0, 100.0 * (rel.max() - 1.0)))
    return out
