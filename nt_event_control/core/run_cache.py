# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Prepared runs on disk: a parameter set run before starts again without sympy, scipy or numba.

Building a run (the model's sympy derivation, ZOH discretization with scipy, the Lyapunov
check, code generation) and importing numba take several times longer than the 12 s PMSM run
itself.  After the offline CLI has built and run a parameter set, it stores here the packed
:class:`~.compiled_run.CompiledRun` as it was *before* the run (every state and coefficient
array), the P-check line it printed, and the path of the kernel's native library
(:mod:`.native`).  The next run of the same resolved parameters (same duration, same package
source) loads that and runs the native library: the same arrays into the same machine code,
so the same doubles (``test/test_run_cache.py``).

The key is the SHA-256 of the resolved parameters (every value, exactly), the number of
samples, the source of :mod:`nt_event_control.core`, the Python and numba versions.  A hit
means this very parameter set passed every check of :func:`.simulator.build_loop` with this
very code, so it is not checked again.  Entries live in ``runs/`` under
:func:`.jit.cache_dir` (about 40 kB each; delete the directory to clear them).
"""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
import json
import os
import pickle
import sys
import tempfile


FORMAT = 1
_memo: dict = {}


@dataclass
class Entry:
    """A prepared run and how to run it."""

    run: object  # CompiledRun, arrays at the run's start
    report: str | None  # the P-check line of the CLI (None: baseline)
    native: object | None  # NativeKernel, or None (then numba runs it)
    native_error: str | None  # why there is no native library


def code_digest() -> str:
    """Hash of the core's source files (what a prepared run was built by)."""
    if 'code' not in _memo:
        here = os.path.dirname(os.path.abspath(__file__))
        h = hashlib.sha256()
        for name in sorted(os.listdir(here)):
            if name.endswith('.py'):
                with open(os.path.join(here, name), 'rb') as fh:
                    h.update(name.encode() + b'\0' + fh.read() + b'\0')
        _memo['code'] = h.hexdigest()
    return _memo['code']


def entry_key(params: dict, n_samples: int) -> str:
    """Return the cache key of a resolved parameter set and run length."""
    from . import jit  # noqa: PLC0415

    text = json.dumps({'params': params, 'samples': n_samples}, sort_keys=True, default=repr)
    h = hashlib.sha256()
    for part in (str(FORMAT), code_digest(), sys.version, jit.numba_version(), text):
        h.update(part.encode() + b'\0')
    return h.hexdigest()[:32]


def _path(key: str) -> str:
    from . import jit  # noqa: PLC0415

    return os.path.join(jit.cache_dir(), 'runs', key + '.pkl')


def lookup(params: dict, n_samples: int) -> Entry | None:
    """Return the stored run of these parameters, or None (not stored, or unreadable)."""
    from . import native as nat  # noqa: PLC0415

    path = _path(entry_key(params, n_samples))
    try:
        with open(path, 'rb') as fh:
            doc = pickle.load(fh)  # noqa: S301 - the user's own cache directory
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
        return None
    if not isinstance(doc, dict) or doc.get('format') != FORMAT:
        return None
    kernel, error = None, doc.get('native_error')
    lib = doc.get('native')
    if lib is not None:
        try:
            kernel = nat.load(os.path.join(os.path.dirname(os.path.dirname(path)), lib[0]), lib[1])
        except nat.NativeUnavailable as exc:
            error = str(exc)
    return Entry(pickle.loads(doc['run']), doc.get('report'), kernel, error)  # noqa: S301


def store(
    params: dict, n_samples: int, run_bytes: bytes, report: str | None, native_path, desc, error
):
    """Write an entry atomically (a failure to write only costs the next run its speed)."""
    path = _path(entry_key(params, n_samples))
    doc = {
        'format': FORMAT,
        'run': run_bytes,
        'report': report,
        'native': (os.path.basename(native_path), desc) if native_path else None,
        'native_error': error,
    }
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix='.run-', suffix='.pkl')
        with os.fdopen(fd, 'wb') as fh:
            pickle.dump(doc, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except OSError:
        return None
    return path
