# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Many PMSM runs in one compiled call, configurations side by side in vector registers (sweep).

A sweep's configurations of one model differ in their arrays (trigger threshold, gains, motor
constants, ...), not in their code.  :func:`lane_module` writes :func:`.loops.loop_pmsm` -- the
loop every offline PMSM run runs, written in passes ``for _ln in range(LANES)`` -- and every
per-sample kernel it calls (the functions of :mod:`..kernels` and the model's generated ones,
:mod:`.codegen`; their very source) as functions of one buffer: an array argument ``pl`` of one
configuration becomes the row offset of ``pl`` in the buffer, and ``pl[i]`` becomes
``buf[(pl + i) * LANES + lane]``.  What a sweep's lanes do not do is fixed first
(:data:`SPECIALIZED`: the non-recursive controller, no record, metrics and link accounted), its
branches folded away and the arguments left unused dropped.  The operations and their order do
not change, only where each configuration's numbers live, so every lane gives the doubles of a
single run (``test/test_sweep.py`` checks the rows against single offline runs;
``test/test_lanes.py`` the lanes against single compiled runs).  The compiler sees LANES
independent, contiguous copies of the same straight-line arithmetic and vectorizes it.

:func:`lane_key` says which prepared runs (:class:`.compiled_run.CompiledRun`) can share a
call (same model code and layout, schedules, metric spec, link format and sensor noise);
:func:`run_lanes` runs up to LANES of them and returns what a sweep keeps of each.
"""

from __future__ import annotations

import ast
import copy
from dataclasses import dataclass
import hashlib

import numpy as np

from . import jit
from . import loops
from .. import kernels as K
from .. import layouts as L


LANES = 16  # configurations per call: 4 AVX2 vectors of doubles per row
# fewer runs than this in a batch run one at a time instead: a batch costs the same with its
# spare lanes, about as much as 6 runs of the one-configuration loop (measured, 240,001 samples:
# 9 ms per lane, 22 ms per single run)
MIN_BATCH = 7
BUFFER = '_LS'  # the buffer's name in the generated source
LANE = '_ln'  # the lane index
ROOT = 'loop_pmsm'
# what the lanes of a sweep fix in loops.loop_pmsm before it is written for them
SPECIALIZED = {
    'kind': loops.NONRECURSIVE,  # the paper's controller (the baseline runs one at a time)
    'recording': False,  # a sweep keeps the accumulators only
    'metered': True,
    'wired': True,
}
# one array of these per configuration (rows of the lane buffer): loop_pmsm's arguments that
# differ between the configurations of a sweep
LANE_ARRAYS = (
    'lp',  # loop state: loops.LP_*
    'b',  # [input gain b of the model]
    'mc',  # model constants (codegen.observer_kernels)
    'oc',  # observer coefficients
    'z',  # observer states
    'est',  # observer estimates
    'otmp',  # observer scratch
    'cc',  # control constants (codegen.control_kernels)
    'lc',  # law coefficients
    'st',  # actuator stage: layouts.ST_*
    'tr',  # trigger: layouts.TR_*
    'xs',  # steady states x*
    'pl',  # plant state: layouts.PL_*
    'pc',  # plant coefficients: layouts.PC_*
    'acc',  # metric accumulators: layouts.MA_*
    'sc',  # the loop's scratch between passes: loops.SC_*
    'wacc',  # link accumulators: L.WA_* and the two rings (last: its length varies)
)
# buffer indices as unsigned integers: numba then adds no test for a negative (from-the-end)
# index, so the compiler sees every address as base + constant + lane
UNSIGNED = '_lane_index'


class LaneUnsupported(jit.JitUnavailable):
    """A kernel cannot be written for lanes (the message says which and why)."""


# ---------------------------------------------------------------- the source transformation


def _functions(texts: list[str]) -> dict:
    """Every top-level function of these module sources by name (later texts win)."""
    out = {}
    for text in texts:
        for node in ast.parse(text).body:
            if isinstance(node, ast.FunctionDef):
                out[node.name] = node
    return out


class _Lanes(ast.NodeTransformer):
    """
    Rewrite one function for lanes (subscripts into the buffer, calls into lane versions).

    Subscripts of lane arrays become subscripts of the buffer; calls of kernels with lane-array
    arguments become calls of their lane versions (made on demand, recursively).

    ``handles``: lane array name -> the expression of its row offset (a parameter of the
    function, or a constant in the loop); ``root``: the loop, where lane subscripts must be
    inside ``for _ln in range(LANES)``.
    """

    def __init__(self, gen, name: str, handles: dict, root: bool):
        self.gen = gen
        self.name = name
        self.handles = handles
        self.root = root
        self.depth = 0 if root else 1

    def _fail(self, node, what: str):
        line = getattr(node, 'lineno', '?')
        raise LaneUnsupported(f'{self.name}, line {line}: {what}')

    def _is_lane(self, node) -> bool:
        return isinstance(node, ast.Name) and node.id in self.handles

    def visit_For(self, node):  # noqa: N802 - ast.NodeTransformer's naming
        lanes = (
            self.root
            and isinstance(node.target, ast.Name)
            and node.target.id == LANE
            and isinstance(node.iter, ast.Call)
            and isinstance(node.iter.func, ast.Name)
            and node.iter.func.id == 'range'
        )
        if lanes:
            self.depth += 1
        node = self.generic_visit(node)
        if lanes:
            self.depth -= 1
        return node

    def visit_Name(self, node):  # noqa: N802
        if node.id in self.handles:
            self._fail(node, f'lane array {node.id!r} used other than indexed or passed on')
        if node.id == 'LANES':
            return ast.copy_location(ast.Constant(LANES), node)
        if node.id in (BUFFER, LANE, UNSIGNED) and not self.root:
            self._fail(node, f'the name {node.id!r} is reserved')
        return node

    def visit_Subscript(self, node):  # noqa: N802
        if not self._is_lane(node.value):
            return self.generic_visit(node)
        if self.depth == 0:
            self._fail(node, f'{node.value.id}[...] outside a lane loop')
        if isinstance(node.slice, (ast.Slice, ast.Tuple)):
            self._fail(node, f'{node.value.id}: only a single index per lane array')
        row = ast.BinOp(self.handles[node.value.id](), ast.Add(), self.visit(node.slice))
        flat = ast.BinOp(
            ast.BinOp(row, ast.Mult(), ast.Constant(LANES)), ast.Add(), ast.Name(LANE, ast.Load())
        )
        index = ast.Call(ast.Name(UNSIGNED, ast.Load()), [flat], [])
        return ast.copy_location(
            ast.Subscript(ast.Name(BUFFER, ast.Load()), index, node.ctx), node
        )

    def visit_Call(self, node):  # noqa: N802
        if node.keywords:
            self._fail(node, 'keyword arguments')
        callee = node.func.id if isinstance(node.func, ast.Name) else None
        lanes = [self._is_lane(a) for a in node.args]
        if not any(lanes):
            return self.generic_visit(node)
        if callee not in self.gen.sources:
            self._fail(node, f'lane array passed to {ast.unparse(node.func)}()')
        if self.depth == 0:
            self._fail(node, f'{callee}() with lane arrays outside a lane loop')
        variant = self.gen.variant(callee, tuple(lanes))
        args = [ast.Name(BUFFER, ast.Load()), ast.Name(LANE, ast.Load())]
        args += [
            self.handles[a.id]() if lane else self.visit(a) for a, lane in zip(node.args, lanes)
        ]
        return ast.copy_location(ast.Call(ast.Name(variant, ast.Load()), args, []), node)

    def rewrite(self, fdef: ast.FunctionDef, lane_params, extra) -> ast.FunctionDef:
        """Return fdef rewritten, its lane parameters dropped (loop) or kept as offsets."""
        fdef = copy.deepcopy(fdef)  # the parsed source serves every lane pattern
        for sub in ast.walk(fdef):
            targets = []
            if isinstance(sub, (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.For)):
                targets = sub.targets if isinstance(sub, ast.Assign) else [sub.target]
            for name in (n for t in targets for n in _bound_names(t)):
                if name in self.handles:
                    self._fail(sub, f'lane array {name!r} assigned')
        args = fdef.args
        if args.vararg or args.kwarg or args.kwonlyargs or args.defaults or args.posonlyargs:
            self._fail(fdef, 'only plain positional parameters')
        kept = [a for a in args.args if not (self.root and a.arg in lane_params)]
        new_args = [ast.arg(p) for p in extra] + [ast.arg(a.arg) for a in kept]
        body = [self.visit(stmt) for stmt in fdef.body]
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            body = body[1:] or [ast.Pass()]
        fdef.name = self.name
        fdef.args = ast.arguments(
            posonlyargs=[], args=new_args, kwonlyargs=[], kw_defaults=[], defaults=[]
        )
        fdef.body = body
        fdef.decorator_list = []
        fdef.returns = None
        return ast.fix_missing_locations(fdef)


class _Generator:
    """The lane versions of the functions reachable from the loop, made once per lane pattern."""

    def __init__(self, sources: dict):
        self.sources = sources
        self.done: dict = {}  # (name, lanes) -> variant name
        self.parts: list[str] = []

    def variant(self, name: str, lanes: tuple) -> str:
        key = (name, lanes)
        if key not in self.done:
            vname = f'{name}__lanes{sum(1 << i for i, f in enumerate(lanes) if f)}'
            self.done[key] = vname
            fdef = self.sources[name]
            params = [a.arg for a in fdef.args.args]
            if len(params) != len(lanes):
                raise LaneUnsupported(
                    f'{name}: called with {len(lanes)} of {len(params)} arguments'
                )
            handles = {p: _name_factory(p) for p, lane in zip(params, lanes) if lane}
            out = _Lanes(self, vname, handles, root=False).rewrite(fdef, (), (BUFFER, LANE))
            self.parts.append(ast.unparse(out))
        return self.done[key]


def _bound_names(target) -> list:
    """Names an assignment target binds (not the arrays it indexes)."""
    if isinstance(target, ast.Name):
        return [target.id]
    if isinstance(target, (ast.Tuple, ast.List)):
        return [n for elt in target.elts for n in _bound_names(elt)]
    if isinstance(target, ast.Starred):
        return _bound_names(target.value)
    return []


def _name_factory(name: str):
    return lambda: ast.Name(name, ast.Load())


def _const_factory(value: int):
    return lambda: ast.Constant(value)


class _Specialize(ast.NodeTransformer):
    """Fix names to constants (their assignments go) and fold the branches that become static."""

    def __init__(self, fixed: dict, constants: dict):
        self.fixed = fixed
        self.constants = constants

    def visit_Assign(self, node):  # noqa: N802
        targets = node.targets
        if len(targets) == 1 and isinstance(targets[0], ast.Name) and targets[0].id in self.fixed:
            return None
        return self.generic_visit(node)

    def visit_Name(self, node):  # noqa: N802
        if node.id in self.fixed and isinstance(node.ctx, ast.Load):
            return ast.copy_location(ast.Constant(self.fixed[node.id]), node)
        return node

    def visit_If(self, node):  # noqa: N802
        node = self.generic_visit(node)
        value = _static_truth(node.test, self.constants)
        if value is None:
            node.body = node.body or [ast.Pass()]
            return node
        return (node.body if value else node.orelse) or None


def _static_truth(test, constants: dict):
    """Return the truth of a test of constants and module constants only, else None."""
    names = {n.id for n in ast.walk(test) if isinstance(n, ast.Name)}
    if not names <= constants.keys() or any(isinstance(n, ast.Call) for n in ast.walk(test)):
        return None
    code = compile(ast.fix_missing_locations(ast.Expression(copy.deepcopy(test))), ROOT, 'eval')
    return bool(eval(code, {'__builtins__': {}}, dict(constants)))  # noqa: S307 - own source


def _specialize(fdef: ast.FunctionDef, fixed: dict, constants: dict) -> ast.FunctionDef:
    fdef = _Specialize(fixed, constants).visit(copy.deepcopy(fdef))
    for sub in ast.walk(fdef):  # a block left empty by the folding
        for field in ('body', 'orelse'):
            block = getattr(sub, field, None)
            if field == 'body' and isinstance(block, list) and not block:
                setattr(sub, field, [ast.Pass()])
    return ast.fix_missing_locations(fdef)


def _is_lane_loop(node) -> bool:
    return isinstance(node, ast.For) and isinstance(node.target, ast.Name) and (
        node.target.id == LANE
    )


def _names(node, bound: bool, skip=None) -> set:
    """Names bound (or loaded) in node's subtree, not looking into ``skip`` nodes."""
    out = set()
    stack = [node]
    while stack:
        sub = stack.pop()
        if skip is not None and sub is not node and skip(sub):
            continue
        if isinstance(sub, ast.Name) and isinstance(sub.ctx, ast.Store if bound else ast.Load):
            out.add(sub.id)
        stack.extend(ast.iter_child_nodes(sub))
    return out


def _check_passes(fdef: ast.FunctionDef) -> None:
    """
    Refuse a local of one lane pass read outside it: with LANES lanes it would be the last's.

    Such a value must go through an array (the scratch ``sc``), as :func:`.loops.loop_pmsm`
    says.  A name a pass binds itself before reading it is that pass's own.
    """
    passes = [n for n in ast.walk(fdef) if _is_lane_loop(n)]
    shared = _names(fdef, True, skip=_is_lane_loop) - {a.arg for a in fdef.args.args}
    for p in passes:
        own = _names(p, True) - {LANE}
        for other in passes:
            if other is p:
                continue
            leak = (_names(other, False) & own) - _names(other, True) - shared
            if leak:
                raise LaneUnsupported(
                    f'{ROOT}, line {other.lineno}: {sorted(leak)} of the pass at line '
                    f'{p.lineno} read in another pass (carry it in an array)'
                )
        outside = (_names(fdef, False, skip=_is_lane_loop) & own) - shared
        if outside:
            raise LaneUnsupported(
                f'{ROOT}: {sorted(outside)} of the pass at line {p.lineno} read outside it'
            )


# ---------------------------------------------------------------- layout and module


def layout(run, window: int) -> dict:
    """Row offset and size of every lane array for this run's sizes (the ring: ``window``)."""
    arrays = _lane_arrays(run, None)
    sizes = {name: arrays[name].size for name in LANE_ARRAYS}
    sizes['wacc'] = L.WA_RING + 2 * window
    out, row = {}, 0
    for name in LANE_ARRAYS:
        out[name] = (row, sizes[name])
        row += sizes[name]
    return out


def _lane_arrays(run, metrics_acc) -> dict:
    """Return this run's arrays of :data:`LANE_ARRAYS` (the ring left empty)."""
    c, s = run.common, run.scenario
    acc = metrics_acc if metrics_acc is not None else np.zeros(L.MA_SIZE)
    return {
        'lp': c[2],
        'b': c[1],
        'mc': c[4],
        'oc': c[5],
        'z': c[6],
        'est': c[7],
        'otmp': c[8],
        'cc': c[9],
        'lc': c[10],
        'st': c[14],
        'tr': c[15],
        'xs': c[16],
        'pl': s[1],
        'pc': s[2],
        'acc': acc,
        'sc': s[9],
        'wacc': np.zeros(0),
    }


def _int_constants(module) -> dict:
    return {
        k: v
        for k, v in vars(module).items()
        if k.isupper() and isinstance(v, int) and not isinstance(v, bool) and k != 'LANES'
    }


def lane_source(modules: list, rows: dict) -> tuple[str, list]:
    """
    Source of the lane module for a run's generated modules and its layout; its functions.

    ``modules``: the run's [(name, text)]: the generic kernels first, then the model's.
    """
    from .codegen import _PRELUDE  # noqa: PLC0415

    kernels_name = modules[0][0]
    texts = [jit.kernel_source(K)] + [text for _, text in modules[1:]]
    sources = _functions(texts)
    gen = _Generator(sources)
    constants = _int_constants(loops)
    root = _functions([jit.kernel_source(loops)])[ROOT]
    root = _specialize(root, SPECIALIZED, constants)
    _check_passes(root)
    handles = {name: _const_factory(rows[name][0]) for name in LANE_ARRAYS}
    out = _Lanes(gen, ROOT, handles, root=True).rewrite(root, handles, ())
    used = _names(out, False)
    out.args.args = [a for a in out.args.args if a.arg in used] + [ast.arg(BUFFER)]
    parts = gen.parts + [ast.unparse(ast.fix_missing_locations(out))]
    head = (
        _PRELUDE
        + f'from {kernels_name} import *\n\n'
        + ''.join(f'{k} = {v!r}\n' for k, v in constants.items())
        + f'LANES = {LANES}\n'
        + f'from numpy import uint64 as {UNSIGNED}\n'
    )
    return head + '\n\n' + '\n\n\n'.join(parts) + '\n', list(gen.done.values())


def lane_parameters(text: str) -> list:
    """Return the parameters of the lane module's loop (its source ``text``), in order."""
    return [a.arg for a in _functions([text])[ROOT].args.args]


def lane_module(modules: list, rows: dict):
    """Import the lane module (its loop compiles at its first call)."""
    body, names = lane_source(modules, rows)
    return jit.load('lanes', body, names + [ROOT], (ROOT,))


# ---------------------------------------------------------------- grouping and running


def lane_key(run, ms: np.ndarray, wt: np.ndarray):
    """
    Return what runs must share to run as lanes of one call, or None (not possible).

    Lanes share the code (the model's generated modules), the sizes of the arrays, the run's
    length and rate, the reference and load schedules, the metric spec, the link format and
    the sensor noise.  The PMSM loop with the non-recursive controller only.
    """
    if not run.pmsm or run.baseline or run.n != 2 or len(run.modules) != 4:
        return None
    s = run.scenario
    sizes = tuple(a.size for a in _lane_arrays(run, None).values())
    h = hashlib.sha256()
    for part in (s[3], s[4], s[5], s[6], np.asarray(ms, dtype=float), np.asarray(wt, float)):
        h.update(np.ascontiguousarray(part).tobytes() + b'|')
    return (
        tuple(name for name, _ in run.modules[:3]),
        sizes,
        run.n_samples,
        run.fs,
        tuple(s[0]),
        h.hexdigest(),
        run.noise_key(),
    )


@dataclass
class LaneBatch:
    """Up to LANES prepared runs of one :func:`lane_key`, packed for one call (picklable)."""

    modules: list  # [(name, text)]: the generic kernels, then the lane module
    params: list  # the lane loop's parameters after k0, k1 (lane_parameters)
    rows: dict  # layout()
    count: int  # runs in the batch; the spare lanes repeat the last one
    head: np.ndarray  # (rows before the ring, LANES): every lane's arrays at the start
    probe: object  # the first run (CompiledRun): rate, length, schedules, sensor noise
    ms: np.ndarray
    wt: np.ndarray


_sources: dict = {}


def make_batches(runs: list, ms: np.ndarray, wt: np.ndarray) -> list:
    """
    Pack runs of one :func:`lane_key` into batches of LANES, with their lane module.

    The module is generated once (and imported here: its loop compiles at its first call).
    The runs are not changed.
    """
    first = runs[0]
    rows = layout(first, int(wt[L.WT_WINDOW]))
    key = (tuple(name for name, _ in first.modules), tuple(sorted(rows.items())))
    if key not in _sources:
        mod = lane_module(first.modules, rows)
        text = jit.module_text(mod)
        _sources[key] = ((mod.__name__, text), lane_parameters(text)[2:])
    lane_mod, params = _sources[key]
    modules = [first.modules[0], lane_mod]
    head_rows = rows['wacc'][0]
    out = []
    for i in range(0, len(runs), LANES):
        part = runs[i:][:LANES]
        head = np.zeros((head_rows, LANES))
        for lane in range(LANES):
            run = part[min(lane, len(part) - 1)]  # spare lanes repeat the last run
            acc = np.zeros(L.MA_SIZE)
            K.metrics_reset(acc)
            for name, arr in _lane_arrays(run, acc).items():
                off, size = rows[name]
                if name == 'wacc':  # the ring starts at zero
                    continue
                if arr.size != size:
                    raise ValueError(f'lane array {name}: {arr.size} values, layout has {size}')
                end = off + size
                head[off:end, lane] = arr
        spec = np.asarray(ms, dtype=float)
        wt = np.asarray(wt, float)
        out.append(LaneBatch(modules, params, rows, len(part), head, part[0], spec, wt))
    return out


def _bind(batch: LaneBatch, table: np.ndarray):
    """Return the loop, its arguments (a fresh buffer: the batch's start) and the buffer."""
    mod = None
    for name, text in batch.modules:
        mod = jit.load_named(name, text)
    kernel = getattr(mod, ROOT)
    rows = batch.rows
    n_rows = max(off + size for off, size in rows.values())
    buf = np.zeros(n_rows * LANES)
    grid = buf.reshape(n_rows, LANES)
    grid[: batch.head.shape[0]] = batch.head
    probe = batch.probe
    s = probe.scenario
    values = {
        'fs': probe.fs,
        'yr': s[0],
        'ref_t': s[3],
        'ref_rpm': s[4],
        'load_t': s[5],
        'load_v': s[6],
        'noise': table,
        'ul': np.zeros(loops.UL_SIZE),
        'ms': batch.ms,
        'wt': batch.wt,
        BUFFER: buf,
    }
    try:
        args = tuple(values[name] for name in batch.params)
    except KeyError as exc:
        raise LaneUnsupported(f'{ROOT}: no lane value for its argument {exc}') from None
    try:
        kernel(0, 0, *args)  # compile, or load from the disk cache
    except jit.compile_errors() as exc:
        raise LaneUnsupported(' '.join(str(exc).split())[:400]) from None
    return kernel, args, grid


def compile_batch(batch: LaneBatch) -> None:
    """Compile the batch's loop (or load it from the disk cache) without running a sample."""
    _bind(batch, np.zeros((0, 2)))


def run_lanes(batch: LaneBatch, noise: np.ndarray | None, progress=None) -> list:
    """
    Run a batch: [(metric accumulators, link accumulators, counts)] per run, in order.

    ``noise``: the runs' shared sensor-noise table (:meth:`.CompiledRun.noise_table`; None:
    noise-free sensors).
    """
    probe = batch.probe
    if noise is None and probe.noise_key() is not None:
        raise ValueError('these runs have sensor noise: pass their noise table')
    kernel, args, grid = _bind(batch, noise if noise is not None else np.zeros((0, 2)))
    rows = batch.rows
    ns = probe.n_samples
    chunks = 10 if progress is not None else 1
    edges = np.linspace(0, ns, chunks + 1).astype(int)
    for k0, k1 in zip(edges[:-1], edges[1:]):
        kernel(int(k0), int(k1), *args)
        if progress is not None:
            progress(int(k1), ns)
    out = []
    for lane in range(batch.count):

        def col(name, stop=None, lane=lane):
            off, size = rows[name]
            end = off + (size if stop is None else stop)
            return grid[off:end, lane].copy()

        st, tr, pl = col('st'), col('tr'), col('pl')
        counts = {
            'trigger_count': int(tr[L.TR_COUNT]),
            'non_finite_candidates': int(st[L.ST_NON_FINITE]),
            'current_limited_samples': int(st[L.ST_LIMITED]),
            'voltage_clipped_samples': int(pl[L.PL_CLIPPED]),
            'drive_tripped': bool(pl[L.PL_TRIPPED]),
        }
        out.append((col('acc'), col('wacc', L.WA_RING), counts))
    return out
