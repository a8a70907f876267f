# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Surface PMSM speed loop of the paper's Sec. 6 (eqs. 30-31, Table 1).

Physical model (dq frame, mechanical speed omega; the drive's own d-axis loop
holds i_d = 0, so the cross-coupling terms vanish):

    J omega'  = n_p psi_f i_q - B omega - T_L
    L_s i_q'  = -R_s i_q - n_p psi_f omega + u_q

States of eq. (31), with omega_ref piecewise constant:

    x_1 = omega_ref - omega
    x_2 = (-n_p psi_f i_q + B omega_ref) / J
    x_1' = x_2 - (B/J) x_1 + d_1,        d_1 = T_L / J
    x_2' = u + f(x) + d_2,               u = b u_q,  b = -n_p psi_f / (J L_s)
    f(x) = [-n_p^2 psi_f^2 x_1 - R_s J x_2 + (n_p^2 psi_f^2 + R_s B) omega_ref] / (J L_s)

**Observer frame.**  Substituting x = x_0 + (omega_ref, B omega_ref / J) shows
that f_1 and f are the same functions of x_0 (the state with omega_ref = 0),
so the observer of eq. (4) gives identical estimates of d_1, d_1', d_2 when run
on x_0 = (-omega, -n_p psi_f i_q / J) with omega_ref = 0 -- and x_0 has no jump
at a reference step, which x has.  The observer therefore runs in that frame
(``OBSERVER_EXO``) and needs no reference.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import random
from typing import TYPE_CHECKING

import numpy as np

from . import kernels as K
from . import layouts as L
from .errors import ParameterError
from .validation import check_finite
from .validation import check_nonnegative
from .validation import check_positive


if TYPE_CHECKING:  # sympy, scipy: imported where used (the parameter schema imports this module)
    from .model import StrictFeedbackModel


OBSERVER_EXO = (0.0,)


@dataclass(frozen=True)
class PMSMParameters:
    """Table 1 of the paper (SI units)."""

    pole_pairs: float = 4.0
    stator_inductance_h: float = 2.0e-4
    stator_resistance_ohm: float = 0.36
    viscous_damping_nms_per_rad: float = 2.637e-6
    rotor_inertia_kgm2: float = 7.066e-6
    flux_linkage_wb: float = 0.0064
    bus_voltage_v: float = 24.0
    rated_current_a: float = 7.0
    rated_speed_rpm: float = 4107.0

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            check_positive(name, getattr(self, name))

    @property
    def torque_constant(self) -> float:
        """n_p psi_f [N m / A]: T_e = n_p psi_f i_q for the model above."""
        return self.pole_pairs * self.flux_linkage_wb

    @property
    def input_gain(self) -> float:
        """B in u = b u_q [(rad/s^3) / V]."""
        return -self.torque_constant / (self.rotor_inertia_kgm2 * self.stator_inductance_h)

    @property
    def voltage_limit_v(self) -> float:
        """|u_q| <= V_dc / sqrt(3) (space-vector modulation)."""
        return self.bus_voltage_v / math.sqrt(3.0)

    def model(self) -> StrictFeedbackModel:
        """Eq. (31) as a :class:`StrictFeedbackModel` with exogenous omega_ref."""
        import sympy as sp  # noqa: PLC0415 - heavy; not needed to read parameters

        from .model import StrictFeedbackModel  # noqa: PLC0415

        x1, x2, w_ref = sp.symbols('x1 x2 omega_ref', real=True)
        c = self.torque_constant**2
        j, ls, rs, b = (
            self.rotor_inertia_kgm2,
            self.stator_inductance_h,
            self.stator_resistance_ohm,
            self.viscous_damping_nms_per_rad,
        )
        f1 = -(b / j) * x1
        f2 = (-c * x1 - rs * j * x2 + (c + rs * b) * w_ref) / (j * ls)
        return StrictFeedbackModel(
            name='pmsm',
            f=[f1, f2],
            disturbed=[True, True],
            input_gain=self.input_gain,
            exogenous=['omega_ref'],
            u_limit=self.voltage_limit_v,
            output_name='speed error omega_ref - omega',
            output_unit='rad/s',
            actuation_name='u_q',
            actuation_unit='V',
            back_emf=self.torque_constant * (w_ref - x1),  # n_p psi_f omega
            resistance=rs,
        )

    def state(
        self, speed_rad_s: float, i_q_a: float, omega_ref_rad_s: float
    ) -> tuple[float, float]:
        """X of eq. (31) from measured speed and q-axis current."""
        return (
            omega_ref_rad_s - speed_rad_s,
            (-self.torque_constant * i_q_a + self.viscous_damping_nms_per_rad * omega_ref_rad_s)
            / self.rotor_inertia_kgm2,
        )

    def signals(self, x1: float, x2: float, omega_ref_rad_s: float) -> tuple[float, float]:
        """(speed [rad/s], i_q [A]) from x of eq. (31): the inverse of :meth:`state`."""
        speed = omega_ref_rad_s - x1
        i_q = (
            self.viscous_damping_nms_per_rad * omega_ref_rad_s - self.rotor_inertia_kgm2 * x2
        ) / self.torque_constant
        return speed, i_q


def overcurrent_trip_current(params: PMSMParameters, multiple) -> float:
    """
    Return the drive's over-current trip level [A]: ``multiple`` x the rated current.

    ``multiple`` is the parameter ``overcurrent_trip_multiple``: a number >= 1
    (below the rating the motor could not carry its rated current), or .inf for
    no trip.
    """
    name = 'overcurrent_trip_multiple'
    if multiple == math.inf:
        return math.inf
    m = check_finite(name, multiple)
    if not m >= 1.0:
        raise ParameterError(
            name, f'must be >= 1 (a multiple of rated_current_a; .inf: no trip), got {m}'
        )
    return m * params.rated_current_a


class PMSMPlant:
    """
    The physical PMSM, integrated exactly (ZOH in u_q and T_L) at the sample period.

    State: speed omega [rad/s], q-axis current i_q [A], rotor angle theta [rad].
    u_q is clipped to the voltage limit; ``voltage_clipped`` counts clipped samples.

    **Over-current trip.**  When |i_q| exceeds ``trip_current_a`` at the end of a
    sample, the drive trips and latches off (below) for the life of this object,
    whatever it is commanded.  ``tripped`` is the latch, ``trip_i_q_a`` the current
    that tripped it and ``trip_time_s`` the sample instant at which it was seen (set
    by :meth:`advance`).  Without a trip the arithmetic is exactly that of an
    untripped plant (the check only reads i_q).

    **The drive off: coasting.**  Tripped, or disabled (``enabled = False``: the plant
    node's safe state when the controller is lost, the simulated SimpleFOC board's
    ``ME0`` with an enable pin), the inverter opens all its switches; it applies
    nothing (:meth:`step` returns 0.0 V) and does not count as clipping.  Modelled per
    sample:

    * no current flows while i_q = 0 and the back-EMF n_p psi_f omega is within the DC
      link (|n_p psi_f omega| <= V_dc / sqrt(3), i.e. below 541 rad/s = 5170 rpm with
      Table 1's motor): the freewheeling diodes are blocked, i_q stays exactly 0 and the
      motor coasts, J omega' = -B omega - T_L (exact ZOH);
    * a current still flowing (the sample after the trip) decays through the diodes
      against the DC link: the winding gets the voltage that brings i_q to 0 at the end
      of the sample (the ZOH row of i_q solved for u_q), clamped to +-V_dc / sqrt(3);
      when the clamp binds, the decay takes more samples (against the link plus the
      back-EMF for a motoring current, minus it for a braking one: from +-31.6 A at
      431 rad/s 0.25 ms and 0.8 ms at 20 kHz).  Real diodes bring the current to 0 in
      between samples: the torque of the decaying current is resolved to one sample;
    * above the DC link (|n_p psi_f omega| > V_dc / sqrt(3): a load spinning the motor
      faster than the bus can hold) the same clamp makes the diodes conduct: a braking
      current (V_dc / sqrt(3) - |e|) / R_s flows, the uncontrolled rectifier.

    Not modelled: the d-axis current and the six-step shape of the diode voltage (its
    dq magnitude lies between V_dc / sqrt(3), used here, and 2 V_dc / 3), and a positive
    current above the link decays more slowly than through real diodes.  This is not an
    active short circuit (0 V with i_d held at 0), which brakes with -n_p psi_f omega /
    R_s: -22 A after a trip at 431 rad/s.

    :meth:`measure` adds white Gaussian sensor noise (standard deviations
    ``speed_noise_rad_s`` and ``current_noise_a``) drawn from CPython's
    ``random.Random(noise_seed)`` (``gauss``), so runs are repeatable; the true state stays in
    ``speed`` and ``i_q``.  A whole run draws the same numbers up front (:meth:`noise_table`).

    The state lives in ``state`` and the coefficients in ``coefficients`` (float64 arrays,
    layout in :mod:`.layouts`); a sample is :func:`.kernels.pmsm_plant_step` (compiled when
    :mod:`.build` attaches the compiled steps).
    """

    def __init__(
        self,
        params: PMSMParameters,
        dt: float,
        speed_rad_s: float = 0.0,
        load_torque_nm: float = 0.0,
        speed_noise_rad_s: float = 0.0,
        current_noise_a: float = 0.0,
        noise_seed: int = 0,
        load_schedule=None,
        trip_current_a: float = math.inf,
    ):
        self.params = params
        from .observer import zoh_discretize  # noqa: PLC0415 - scipy

        self.dt = check_positive('sample period', dt)
        p = params
        kt, j, ls, rs, b = (
            p.torque_constant,
            p.rotor_inertia_kgm2,
            p.stator_inductance_h,
            p.stator_resistance_ohm,
            p.viscous_damping_nms_per_rad,
        )
        a = np.array([[-b / j, kt / j, 0.0], [-kt / ls, -rs / ls, 0.0], [1.0, 0.0, 0.0]])
        bm = np.array([[0.0, -1.0 / j], [1.0 / ls, 0.0], [0.0, 0.0]])
        ad, bd = zoh_discretize(a, bm, dt)
        self.voltage_limit = p.voltage_limit_v
        self.speed_noise = check_nonnegative('speed_noise_rpm', speed_noise_rad_s)
        self.current_noise = check_nonnegative('current_noise_a', current_noise_a)
        self.noise_seed = int(noise_seed)
        self.load_schedule = load_schedule  # T_L(t) [N m] for advance(); None: no load
        self.trip_current = (
            math.inf
            if trip_current_a == math.inf
            else check_positive('trip current', trip_current_a)
        )
        co = np.zeros(L.PC_SIZE)
        co[:15] = np.hstack([ad, bd]).ravel()  # the rows of [Ad | Bd]
        co[L.PC_LIMIT] = self.voltage_limit
        co[L.PC_TRIP] = self.trip_current
        co[L.PC_KT] = kt
        co[L.PC_B] = b
        co[L.PC_J] = j
        co[L.PC_SPEED_NOISE] = self.speed_noise
        co[L.PC_CURRENT_NOISE] = self.current_noise
        am = np.array([[-b / j, 0.0], [1.0, 0.0]])  # coasting: omega, theta with i_q = 0
        cd, cb = zoh_discretize(am, np.array([[-1.0 / j], [0.0]]), dt)
        co[L.PC_COAST_WW], co[L.PC_COAST_WT] = float(cd[0, 0]), float(cb[0, 0])
        co[L.PC_COAST_TW], co[L.PC_COAST_TT] = float(cd[1, 0]), float(cb[1, 0])
        self.coefficients = co
        self.state = np.zeros(L.PL_SIZE)
        self.state[L.PL_TRIP_TIME] = math.nan
        self._step = K.pmsm_plant_step  # the kernels, compiled when build attaches them
        self._noise = K.noise_table
        self.reset(speed_rad_s, load_torque_nm)

    @property
    def compiled(self) -> bool:
        """Return whether the compiled steps run (else the same kernels as plain Python)."""
        return self._step is not K.pmsm_plant_step

    def use_python(self) -> None:
        """Run the kernels as plain Python from now on."""
        self._step, self._noise = K.pmsm_plant_step, K.noise_table

    # the state, as attributes (views of ``state``)
    speed = property(
        lambda self: float(self.state[L.PL_SPEED]),
        lambda self, v: self.state.__setitem__(L.PL_SPEED, v),
        doc='True speed omega [rad/s].',
    )
    i_q = property(
        lambda self: float(self.state[L.PL_IQ]),
        lambda self, v: self.state.__setitem__(L.PL_IQ, v),
        doc='True q-axis current [A].',
    )
    theta = property(
        lambda self: float(self.state[L.PL_THETA]),
        lambda self, v: self.state.__setitem__(L.PL_THETA, v),
        doc='Rotor angle [rad].',
    )

    @property
    def voltage_clipped(self) -> int:
        """Return how many samples had u_q clipped to the voltage limit."""
        return int(self.state[L.PL_CLIPPED])

    @property
    def tripped(self) -> bool:
        """Return the over-current latch."""
        return bool(self.state[L.PL_TRIPPED])

    @property
    def enabled(self) -> bool:
        """
        Return the drive's enable state: True from construction.

        False: disabled, it coasts from the next sample on (see the class docstring) until
        enabled again.  A tripped drive stays off whatever this says (:attr:`off`).
        """
        return not self.state[L.PL_DISABLED]

    @enabled.setter
    def enabled(self, value: bool) -> None:
        self.state[L.PL_DISABLED] = 0.0 if value else 1.0

    @property
    def off(self) -> bool:
        """Return whether the drive applies nothing (tripped or disabled): it coasts."""
        return bool(self.state[L.PL_TRIPPED] or self.state[L.PL_DISABLED])

    @property
    def trip_i_q_a(self) -> float | None:
        """Return the current that tripped the drive [A] (None: not tripped)."""
        return float(self.state[L.PL_TRIP_IQ]) if self.tripped else None

    @property
    def trip_time_s(self) -> float | None:
        """Return the sample instant at which the trip was seen [s] (None: not yet)."""
        v = float(self.state[L.PL_TRIP_TIME])
        return None if math.isnan(v) else v

    def reset(self, speed_rad_s: float, load_torque_nm: float = 0.0) -> None:
        """
        Steady state at the given speed and load (i_q balances friction and load).

        The angle restarts at 0 and the noise generator at its seed; the trip latch and the
        clip count are for the life of the object.
        """
        p = self.params
        st = self.state
        speed = float(speed_rad_s)
        st[L.PL_THETA] = 0.0
        st[L.PL_SPEED] = speed
        st[L.PL_IQ] = (p.viscous_damping_nms_per_rad * speed + load_torque_nm) / p.torque_constant
        self._rng = random.Random(self.noise_seed)

    def measure(self) -> tuple[float, float]:
        """(speed [rad/s], i_q [A]) as a sensor sees them: true values plus noise."""
        if self.speed_noise or self.current_noise:
            g = self._rng.gauss
            return self.speed + g(0.0, self.speed_noise), self.i_q + g(0.0, self.current_noise)
        return self.speed, self.i_q

    def noise_state(self):
        """Return the noise generator's state (``random.Random.getstate()``) at the next sample."""
        return self._rng.getstate()

    def skip_noise(self, state) -> None:
        """Continue the noise from ``state`` (after a whole run drew its samples' noise)."""
        self._rng.setstate(state)

    def noise_table(self, samples: int):
        """
        Return the sensor noise of the next ``samples`` samples, (speed [rad/s], i_q [A]) each.

        The doubles :meth:`measure` would add, in its order; the generator advances alike.
        """
        out = np.empty((samples, 2))
        self._noise(self.coefficients, noise_uniforms(self._rng, samples), out)
        return out

    def advance(self, u_q: float, t: float) -> tuple[float, float]:
        """
        Advance over [t, t + dt) with u_q and the load schedule's T_L(t).

        Returns (applied u_q, T_L).  The one per-sample plant update of both the
        offline simulator and the plant node.
        """
        tl = self.load_schedule(t) if self.load_schedule is not None else 0.0
        u_q = self.step(u_q, tl)
        st = self.state
        if st[L.PL_TRIPPED] and math.isnan(st[L.PL_TRIP_TIME]):
            st[L.PL_TRIP_TIME] = t + self.dt
        return u_q, tl

    def step(self, u_q: float, load_torque_nm: float) -> float:
        """
        Advance one sample with u_q [V] and T_L [N m] held.

        Returns the applied u_q (clipped; 0 while the drive is off: it coasts).
        """
        return self._step(self.state, self.coefficients, u_q, load_torque_nm)


def noise_uniforms(rng: random.Random, samples: int) -> np.ndarray:
    """
    Return the 2 x ``samples`` doubles of ``rng.random()`` that as many gauss pairs use.

    Drawn at once as 32-bit words of the same generator (``getrandbits``: the words in the
    order ``random()`` takes them), each double made as ``random()`` makes it from two words
    (27 + 26 bits over 2^53): the generator ends where the gauss calls would leave it.
    """
    if rng.getstate()[2] is not None:
        raise ValueError('the generator holds half a pair of normals (odd number of gauss calls)')
    raw = rng.getrandbits(128 * samples).to_bytes(16 * samples, 'little') if samples else b''
    words = np.frombuffer(raw, dtype='<u4').reshape(samples, 2, 2)
    hi = (words[:, :, 0] >> 5).astype(float)
    lo = (words[:, :, 1] >> 6).astype(float)
    return (hi * 67108864.0 + lo) * (1.0 / 9007199254740992.0)
