# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Generate the model-specific kernels from the model's sympy expressions and compile them.

The model's f_i (eq. 1), steady states x*_i (eqs. 8-9), y_r(t) and simulated disturbances are
functions that sympy's ``lambdify`` writes as Python source (what the objects of the core call when
nothing is compiled). This module takes that very source, lifts every floating-point literal into a
coefficient array (so one compiled function serves every parameter value: a sweep over J or epsilon
compiles nothing new) and wraps it in functions with fixed array arguments that numba compiles:

* ``f`` module (:func:`observer_kernels`): f_1..f_n, the observer bank step of eq. (4) for the
  model's disturbed channels, and the baseline controller step (which needs f);
* ``control`` module (:func:`control_kernels`): x*_1..x*_{n+1} (eq. 9), the back-EMF of a motor
  model (its current limit) and the controller step (steady state, the law of eq. 11 for the
  model's n, current limit, saturation, trigger);
* ``scenario`` module (:func:`scenario_kernels`): y_r(t), the simulated disturbances, the
  strict-feedback plant's RK4 step and the closed-loop runs of :mod:`.loops`.

Every literal keeps the exact value of the lambdified function (it is parsed from the same
text), and the expression trees are unchanged.  Everything else the generated functions do is a
call of :mod:`..kernels`; see :mod:`.jit` for caching.
"""

from __future__ import annotations

import ast
import functools
import inspect
import textwrap

import numpy as np

from . import jit
from . import loops
from .. import kernels


class CodegenError(jit.JitUnavailable):
    """The model's expressions cannot be written as compiled code (the message says why)."""


class _LiftFloats(ast.NodeTransformer):
    """Replace every float literal with ``<array>[k]``, collecting the values in order."""

    def __init__(self, consts: list, array: str):
        self.consts = consts
        self.array = array

    def visit_Constant(self, node):  # noqa: N802 - ast.NodeTransformer's naming
        if isinstance(node.value, float):
            self.consts.append(node.value)
            return ast.copy_location(
                ast.Subscript(
                    value=ast.Name(self.array, ast.Load()),
                    slice=ast.Constant(len(self.consts) - 1),
                    ctx=ast.Load(),
                ),
                node,
            )
        if isinstance(node.value, complex):
            raise CodegenError('complex literals cannot be compiled')
        return node


def _lambdified(fn) -> tuple[list[str], list[ast.stmt]]:
    """Argument names and body statements of a function sympy's lambdify wrote."""
    try:
        src = textwrap.dedent(inspect.getsource(fn))
    except (OSError, TypeError) as exc:
        raise CodegenError(f'no source for {fn!r}: {exc}') from None
    fdef = ast.parse(src).body[0]
    if not isinstance(fdef, ast.FunctionDef) or fdef.args.vararg or fdef.args.kwarg:
        raise CodegenError('unexpected lambdify output')
    return [a.arg for a in fdef.args.args], fdef.body


def _function(
    name: str,
    params: list[str],
    prelude: list[str],
    fn,
    consts: list,
    array: str,
    out: str | None = None,
) -> str:
    """
    Source of ``def name(params)``: the prelude, then fn's lambdified body with floats lifted.

    ``out``: write the returned list element-wise into that array instead of returning it.
    """
    _, body = _lambdified(fn)
    lifter = _LiftFloats(consts, array)
    body = [lifter.visit(stmt) for stmt in body]
    ret = body[-1]
    if not isinstance(ret, ast.Return):
        raise CodegenError('unexpected lambdify output (no final return)')
    stmts = body[:-1]
    if out is None:
        stmts.append(ret)
    else:
        elts = ret.value.elts if isinstance(ret.value, (ast.List, ast.Tuple)) else [ret.value]
        for i, elt in enumerate(elts):
            target = ast.Subscript(ast.Name(out, ast.Load()), ast.Constant(i), ast.Store())
            stmts.append(ast.Assign(targets=[target], value=elt, lineno=0))
    lines = [f"def {name}({', '.join(params)}):"] + ['    ' + p for p in prelude]
    for stmt in stmts:
        ast.fix_missing_locations(stmt)
        lines += ['    ' + line for line in ast.unparse(stmt).splitlines()]
    return '\n'.join(lines)


def _unpack(argnames: list[str], sources: list[str]) -> list[str]:
    return [f'{a} = {s}' for a, s in zip(argnames, sources)]


_PRELUDE = (
    'import math\n'
    'from math import *  # the names sympy prints (sin, cos, exp, pi, ...)\n'
    'from builtins import abs\n'
    'Abs = abs\n'
    'ln = log\n'
    'ceiling = ceil\n'
    'E = e\n'
)


class Generated:
    """A compiled generated module and the coefficient array its literals were lifted into."""

    def __init__(self, module, consts: list):
        self.module = module
        self.consts = np.array(consts, dtype=float) if consts else np.zeros(1)


def _compile(kind, parts: list[str], functions: list[str], imports: list, entry_points, python):
    head = _PRELUDE + ''.join(f'from {m.__name__} import *\n' for m in imports)
    body = head + '\n\n' + '\n\n\n'.join(parts) + '\n'
    return jit.load(kind, body, functions, entry_points, python)


# ---------------------------------------------------------------- f and the observer bank


def _memo(owner, key, make):
    cache = owner.__dict__.setdefault('_compiled_kernels', {})
    if key not in cache:
        cache[key] = make()
    return cache[key]


def observer_kernels(model, python: bool = False) -> Generated:
    """
    f_i, f_values, the bank step/reset of eq. (4) and the baseline step, for ``model``.

    ``python``: the same module imported as plain Python (:func:`.jit.load`), here and below.
    """
    return _memo(model, ('f', python), lambda: _observer_kernels(model, python))


def _observer_kernels(model, python) -> Generated:
    n = model.n
    xs = [f'x{i + 1}' for i in range(n)]
    exo = list(model.exogenous)
    consts: list = []
    parts = []
    funcs = []
    for i, fn in enumerate(model.f_functions()):
        argnames, _ = _lambdified(fn)
        sources = [f'_x[{j}]' for j in range(n)] + [f'_exo[{j}]' for j in range(len(exo))]
        if argnames != xs + exo:
            raise CodegenError(f'f_{i + 1}: unexpected arguments {argnames}')
        parts.append(
            _function(
                f'f_{i + 1}', ['_mc', '_x', '_exo'], _unpack(argnames, sources), fn, consts, '_mc'
            )
        )
        funcs.append(f'f_{i + 1}')
    parts.append(
        'def f_values(_mc, _x, _exo, _out):\n'
        + '\n'.join(f'    _out[{i}] = f_{i + 1}(_mc, _x, _exo)' for i in range(n))
    )
    # observer bank: channel c at z[off:off+r], [Ad|Bd] rows at oc[co:co + r (r + 2)]
    reset, step, est = [], [], []
    off = co = e = 0
    for ch in model.disturbed_channels:
        i = ch - 1
        r = n - ch + 2
        nxt = f'_x[{i + 1}]' if i + 1 < n else '_u'
        step.append(
            f'    zoh_channel_step(_z, {off}, {r}, _oc, {co}, {nxt} + f_{ch}(_mc, _x, _exo), '
            f'_x[{i}], _tmp)'
        )
        reset.append(f'    _z[{off}] = _x[{i}]')
        reset += [f'    _z[{off + j}] = 0.0' for j in range(1, r)]
        est += [f'    _est[{e + j - 1}] = _z[{off + j}]' for j in range(1, r)]
        off += r
        co += r * (r + 2)
        e += r - 1
    body_est = est or ['    pass']
    parts.append('def bank_reset(_z, _est, _x):\n' + '\n'.join(reset + body_est))
    parts.append(
        'def bank_step(_mc, _oc, _z, _est, _tmp, _x, _u, _exo):\n' + '\n'.join(step + body_est)
    )
    parts.append(
        'def baseline_step(_mc, _bc, _bs, _fv, _st, _tr, _t, _x, _yr, _exo):\n'
        '    f_values(_mc, _x, _exo, _fv)\n'
        '    w = baseline_candidate(_bc, _bs, _fv, _x, _yr[0], _yr[1])\n'
        '    res = actuate(_st, _tr, _t, w)\n'
        '    if res[4]:\n'
        '        baseline_reset(_bc, _bs)\n'
        '    return res'
    )
    funcs += ['f_values', 'bank_reset', 'bank_step', 'baseline_step']
    entry = ('bank_step', 'baseline_step')
    imports = [jit.generic_kernels(python)]
    return Generated(_compile('f', parts, funcs, imports, entry, python), consts)


# ---------------------------------------------------------------- steady states, law, controller


def control_kernels(steady_state, python: bool = False) -> Generated:
    """x* (eq. 9) and the controller step (law of eq. 11, current limit, trigger) of a model."""
    return _memo(steady_state, ('control', python), lambda: _control_kernels(steady_state, python))


def _control_kernels(steady_state, python) -> Generated:
    n = steady_state.model.n
    model = steady_state.model
    argnames, _ = _lambdified(steady_state._fn)
    yr = [f'yr_{k}' for k in range(n + 1)]
    est = [s.name for s in steady_state.estimate_symbols]
    exo = list(model.exogenous)
    if argnames != yr + est + exo:
        raise CodegenError(f'steady state: unexpected arguments {argnames}')
    sources = (
        [f'_yr[{k}]' for k in range(n + 1)]
        + [f'_est[{k}]' for k in range(len(est))]
        + [f'_exo[{k}]' for k in range(len(exo))]
    )
    consts: list = []
    parts = [
        _function(
            'steady_state',
            ['_mc', '_yr', '_est', '_exo', '_out'],
            _unpack(argnames, sources),
            steady_state._fn,
            consts,
            '_mc',
            out='_out',
        )
    ]
    funcs = ['steady_state', 'controller_step']
    emf = model.back_emf_function()
    if emf is None:
        parts.append(
            'def controller_step(_mc, _lc, _st, _tr, _xs, _t, _x, _yr, _est, _exo):\n'
            '    steady_state(_mc, _yr, _est, _exo, _xs)\n'
            f'    return actuate(_st, _tr, _t, law_w(_lc, _x, _xs, {n}))'
        )
    else:  # a motor: the current limit around its back-EMF (kernels.limit_current)
        names, _ = _lambdified(emf)
        xs_exo = [f'x{i + 1}' for i in range(n)] + exo
        if names != xs_exo:
            raise CodegenError(f'back_emf: unexpected arguments {names}')
        src = [f'_x[{j}]' for j in range(n)] + [f'_exo[{k}]' for k in range(len(exo))]
        parts.append(
            _function('back_emf', ['_mc', '_x', '_exo'], _unpack(names, src), emf, consts, '_mc')
        )
        parts.append(
            'def controller_step(_mc, _lc, _st, _tr, _xs, _t, _x, _yr, _est, _exo):\n'
            '    steady_state(_mc, _yr, _est, _exo, _xs)\n'
            f'    w = law_w(_lc, _x, _xs, {n})\n'
            '    return actuate_limited(_st, _tr, _t, w, back_emf(_mc, _x, _exo))'
        )
        funcs.append('back_emf')
    entry = ('controller_step',)
    imports = [jit.generic_kernels(python)]
    return Generated(_compile('control', parts, funcs, imports, entry, python), consts)


# ---------------------------------------------------------------- scenario: y_r, plant, loops


def _expressions_function(name: str, fn, const_values, consts: list) -> str:
    """``name(_c, _t, _out)`` from a lambdified function of t (or constant values)."""
    if const_values is not None:
        start = len(consts)
        consts.extend(float(v) for v in const_values)
        body = '\n'.join(f'    _out[{k}] = _c[{start + k}]' for k in range(len(const_values)))
        return f'def {name}(_c, _t, _out):\n' + (body or '    pass')
    argnames, _ = _lambdified(fn)
    if argnames != ['t']:
        raise CodegenError(f'{name}: unexpected arguments {argnames}')
    return _function(name, ['_c', '_t', '_out'], ['t = _t'], fn, consts, '_c', out='_out')


def scenario_kernels(f_kernels: Generated, control, reference=None, plant=None, python=False):
    """
    Compile the loops of :mod:`.loops` bound to these kernels, with y_r(t) and d(t) if given.

    ``reference``: an :class:`~..reference.ExpressionReference` (strict-feedback models);
    ``plant``: a :class:`~..robot_arm.StrictFeedbackPlant` (its disturbance expressions);
    ``python``: plain Python (``f_kernels`` and ``control`` must be too).
    """
    consts: list = []
    parts = []
    if reference is not None:
        const = reference._const if reference.constant else None
        parts.append(_expressions_function('reference_derivs', reference._fn, const, consts))
    else:
        parts.append('def reference_derivs(_c, _t, _out):\n    pass')
    if plant is not None:
        parts.append(_expressions_function('disturbance', plant._d, None, consts))
    else:
        parts.append('def disturbance(_c, _t, _out):\n    pass')
    imports = [jit.generic_kernels(python), f_kernels.module]
    stubs = []  # a loop's branch that this run never takes still needs its names
    if control is not None:
        imports.append(control.module)
        if not hasattr(control.module, 'back_emf'):  # not a motor: loop_pmsm is not run
            stubs.append('def back_emf(_mc, _x, _exo):\n    raise ValueError("no back-EMF")')
    else:  # a baseline run: no steady states
        stubs += [
            'def controller_step(_mc, _lc, _st, _tr, _xs, _t, _x, _yr, _est, _exo):\n'
            '    return actuate(_st, _tr, _t, 0.0)',
            'def steady_state(_mc, _yr, _est, _exo, _out):\n    pass',
            'def back_emf(_mc, _x, _exo):\n    return 0.0',
        ]
    parts += stubs
    parts.append(loops_source())
    funcs = ['reference_derivs', 'disturbance'] + list(loops.FUNCTIONS)
    funcs += [text.split('(', 1)[0].removeprefix('def ') for text in stubs]
    entry = loops.ENTRY_POINTS
    return Generated(_compile('scenario', parts, funcs, imports, entry, python), consts)


@functools.lru_cache(maxsize=None)
def loops_source() -> str:
    """:mod:`.loops` without its imports and its stand-ins for the generated functions."""
    tree = ast.parse(jit.kernel_source(loops))
    keep = []
    for node in tree.body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        if isinstance(node, ast.FunctionDef) and node.name in loops.GENERATED:
            continue
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id in ('FUNCTIONS', 'GENERATED', 'ENTRY_POINTS')
            for t in node.targets
        ):
            continue
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            continue  # the module docstring
        keep.append(node)
    return ast.unparse(ast.Module(body=keep, type_ignores=[]))


def kernels_version() -> str:
    """Short hash of the generic kernels' source (what a cached module was compiled from)."""
    return jit.module_name('kernels', jit.kernel_source(kernels)).rsplit('_', 1)[-1][:8]
