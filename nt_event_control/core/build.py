# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Build the core objects from a resolved parameter dict (see :mod:`.params`).

Every rule is checked here or in the constructors this calls, each failure a
:class:`~.errors.ParameterError` naming the parameter.  The ROS nodes and the
offline simulator both build through these functions, which attach the compiled per-sample
steps (:mod:`.compiled.attach`) to what they build.
"""

from __future__ import annotations

from .baseline import CommandFilteredBackstepping
from .compiled.attach import attach
from .control_law import NonRecursiveLaw
from .controller import EventTriggeredController
from .errors import ParameterError
from .model import StrictFeedbackModel
from .observer import ObserverBank
from .pmsm import OBSERVER_EXO
from .pmsm import overcurrent_trip_current
from .pmsm import PMSMParameters
from .pmsm import PMSMPlant
from .reference import ExpressionReference
from .reference import rpm_to_rad_s
from .reference import Schedule
from .robot_arm import robot_arm_model
from .robot_arm import StrictFeedbackPlant
from .steady_state import SteadyState
from .trigger import FixedThresholdTrigger
from .trigger import RelativeAbsoluteTrigger
from .validation import check_finite
from .validation import check_positive


PMSM_FIELDS = tuple(PMSMParameters.__dataclass_fields__)


def sample_period(params) -> float:
    """1 / sample_rate_hz [s]."""
    return 1.0 / check_positive('sample_rate_hz', params['sample_rate_hz'])


def pmsm_parameters(params) -> PMSMParameters:
    """Table 1 values from the parameter dict."""
    return PMSMParameters(**{k: params[k] for k in PMSM_FIELDS})


def build_model(params) -> StrictFeedbackModel:
    """Return the plant model named by ``model``."""
    name = params['model']
    if name == 'pmsm':
        return pmsm_parameters(params).model()
    if name == 'robot_arm':
        return robot_arm_model()
    if name == 'strict_feedback':
        f = params['f_expressions']
        if not f:
            raise ParameterError('f_expressions', 'needs one expression per channel (n >= 1)')
        try:
            return StrictFeedbackModel(
                name='strict_feedback',
                f=list(f),
                disturbed=list(params['disturbed_channels']),
                input_gain=params['input_gain'],
                u_limit=params['u_limit'] or None,
            )
        except (TypeError, SyntaxError) as exc:
            raise ParameterError('f_expressions', f'cannot parse: {exc}') from None
    raise ParameterError('model', f'unknown model {name!r}')


def observer_exo(params) -> tuple:
    """Exogenous values the observer's f_i use (the PMSM runs in the omega_ref = 0 frame)."""
    return OBSERVER_EXO if params['model'] == 'pmsm' else ()


def build_observer(
    params, model: StrictFeedbackModel | None = None, compiled=None, warm_up=True
) -> ObserverBank:
    """
    Return the observer bank of eq. (4), ZOH-discretized at the sample period.

    ``compiled`` (here and in the other build functions): None -- the compiled per-sample
    path when numba is available, False -- the same functions as plain Python, True -- compiled
    or an error.
    ``warm_up``: compile (or load) the per-sample step now, not at the first sample.
    """
    model = model or build_model(params)
    gains = {ch: params[f'observer_gains_{ch}'] for ch in model.disturbed_channels}
    bws = {ch: params[f'observer_bandwidth_{ch}'] for ch in model.disturbed_channels}
    return attach(ObserverBank(model, gains, bws, sample_period(params)), compiled, warm_up)


def current_band(params, model: StrictFeedbackModel) -> float | None:
    """
    Return R_s ``current_limit_a`` [V], the current limit's band (None: off), checked.

    ``current_limit_a`` (PMSM only): 0 is off; else > 0 A, and R_s x it must exceed the
    trigger threshold m, because the band the candidate is clamped to is narrowed by m (see
    :class:`~.controller.EventTriggeredController`).  Checked here at start and by
    :func:`build_law`, the gate of every live change of m.
    """
    name = 'current_limit_a'
    limit = params.get(name, 0.0)
    limit = check_finite(name, limit)
    if limit == 0.0:
        return None
    if not limit > 0.0:
        raise ParameterError(name, f'must be > 0 A (0: no current limit), got {limit}')
    if model.back_emf_function() is None:
        raise ParameterError(name, f'the {model.name} model has no motor current to limit')
    if params['controller_type'] != 'nonrecursive':
        raise ParameterError(
            name,
            f"applies to controller_type 'nonrecursive' only (the baseline has no current "
            f"limit), got {params['controller_type']!r}; set it to 0",
        )
    band = model.resistance * limit
    m = params['m']
    if not band > m:
        raise ParameterError(
            name,
            f'R_s x current_limit_a = {model.resistance:g} ohm x {limit:g} A = {band:.4g} V must '
            f'exceed the trigger threshold m = {m:g} V (the command is kept within '
            f'R_s x current_limit_a - m of the back-EMF, so that the held value, up to m away '
            f'from it, stays within the limit): current_limit_a > {m / model.resistance:.4g} A',
        )
    return band


def build_law(params, model: StrictFeedbackModel) -> NonRecursiveLaw:
    """
    Control law (11) with trigger units scaled by the model's input gain.

    Also checks m against ``current_limit_a`` (:func:`current_band`): the controller node
    checks every live change of m, m_bar, epsilon, L, K, P by building the law.
    """
    if len(params['gain_K']) != model.n:
        raise ParameterError(
            'gain_K', f"needs {model.n} entries (the model's order), got {len(params['gain_K'])}"
        )
    law = NonRecursiveLaw(
        L=params['high_gain_L'],
        K=params['gain_K'],
        P=params['lyapunov_P'] or None,
        epsilon=params['epsilon'],
        m=params['m'],
        m_bar=params['m_bar'],
        input_gain=model.input_gain,
    )
    current_band(params, model)  # m is valid by now
    return law


def build_controller(
    params,
    model: StrictFeedbackModel | None = None,
    compiled=None,
    warm_up=True,
    steady_state: SteadyState | None = None,
):
    """
    Return the controller named by ``controller_type``.

    Both have ``step(t, x, yr, est, exo)``.  ``steady_state``: the model's, derived before
    (the sympy derivation of eq. 8 is the slow part of building).
    """
    model = model or build_model(params)
    kind = params['controller_type']
    if kind == 'nonrecursive':
        law = build_law(params, model)
        ctrl = EventTriggeredController(
            steady_state if steady_state is not None else SteadyState(model),
            law,
            FixedThresholdTrigger(params['m']),
            model.u_limit,
            current_band=current_band(params, model),
            sample_period_s=sample_period(params),
        )
        return attach(ctrl, compiled, warm_up)
    if kind == 'baseline':
        current_band(params, model)  # refuses a current limit
        trig = RelativeAbsoluteTrigger(
            params['baseline_gamma'], params['baseline_sigma'], params['baseline_t_max_s']
        )
        ctrl = CommandFilteredBackstepping(
            model,
            params['baseline_gains'],
            params['baseline_filter_bandwidths'],
            trig,
            sample_period(params),
            model.u_limit,
        )
        return attach(ctrl, compiled, warm_up)
    raise ParameterError('controller_type', f"must be 'nonrecursive' or 'baseline', got {kind!r}")


class Reference:
    """
    What the controller tracks: y_r and its derivatives, and the exogenous values at t.

    PMSM: y_r = 0 (x_1 = omega_ref - omega) and the exogenous omega_ref [rad/s]
    from the speed schedule.  Other models: y_r(t) from ``reference_expression``.
    """

    def __init__(self, params, model: StrictFeedbackModel):
        self.n = model.n
        if params['model'] == 'pmsm':
            sched = Schedule(
                params['reference_times_s'],
                params['reference_speed_rpm'],
                'reference_times_s',
                'reference_speed_rpm',
            )
            self.speed_schedule_rpm = sched
            self.expression = None
            self._zero = (0.0,) * (model.n + 1)
            self.derivatives = lambda t: self._zero
            self.exo = lambda t: (rpm_to_rad_s(sched(t)),)
            self.change_times = sched.change_times()
        else:
            ref = ExpressionReference(params['reference_expression'], model.n)
            self.expression = ref
            self.derivatives = ref.derivatives
            self.exo = lambda t: ()
            self.change_times = []


def build_plant(params, model: StrictFeedbackModel | None = None, compiled=None, warm_up=True):
    """
    Return the simulated plant: :class:`PMSMPlant` or :class:`StrictFeedbackPlant`.

    (A strict-feedback plant has no per-sample compiled step of its own: it runs compiled
    inside the offline loop only, :mod:`.compiled.loops`.)
    """
    dt = sample_period(params)
    if params['model'] == 'pmsm':
        load = Schedule(
            params['load_times_s'], params['load_torque_nm'], 'load_times_s', 'load_torque_nm'
        )
        pm = pmsm_parameters(params)
        plant = PMSMPlant(
            pm,
            dt,
            rpm_to_rad_s(params['initial_speed_rpm']),
            load(0.0),
            speed_noise_rad_s=rpm_to_rad_s(params['speed_noise_rpm']),
            current_noise_a=params['current_noise_a'],
            noise_seed=params['noise_seed'],
            load_schedule=load,
            trip_current_a=overcurrent_trip_current(pm, params['overcurrent_trip_multiple']),
        )
        return attach(plant, compiled, warm_up)
    model = model or build_model(params)
    return StrictFeedbackPlant(
        model,
        dt,
        params['initial_state'],
        params['disturbance_expressions'],
        params['plant_substeps'],
    )
