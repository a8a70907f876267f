# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A whole-run kernel as a native shared library, loaded with ctypes: no numba in the process.

Importing numba and loading its cached machine code costs about 1.3 s of CPU on a slow machine
before the first sample (more than a whole 12 s run); the offline CLI's cached path
(:mod:`.run_cache`) avoids both.  When a run's loop kernel has been compiled by numba,
:func:`build` wraps it in a C-callable entry (``numba.cfunc``: the arguments as arrays of
pointers, shapes, integers and doubles), emits the *same optimized LLVM module* as position
independent object code for this CPU, and links it with the system C compiler into a shared
library in the kernel cache directory (:func:`.jit.cache_dir`).  :func:`load` opens it with
ctypes.  The machine code comes from the module numba runs itself, so both give the same
doubles (``test/test_native.py``).

Without a C compiler (``cc``, or ``$CC``) nothing is built and the callers use numba as before.
The kernels raise no exceptions (no allocation, numpy's error model); should one raise anyway,
the library prints a line and aborts the process rather than continue with a wrong state.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile

import numpy as np


ENTRY = 'ntec_entry'
# what numba's generated code may reference beyond libc, libm and libpython: raising paths
STUBS = r"""
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
static void ntec_fail(const char *what) {
    fprintf(stderr, "nt_event_control native kernel: %s; aborting\n", what);
    abort();
}
void NRT_Free(void *p) { free(p); }
void NRT_MemInfo_call_dtor(void *m) { (void)m; ntec_fail("NRT_MemInfo_call_dtor"); }
void numba_do_raise(void *e) { (void)e; ntec_fail("an exception was raised"); }
void *numba_gil_ensure(void) { return 0; }  /* called through ctypes.PyDLL: the GIL is held */
void numba_gil_release(void *s) { (void)s; }
void *numba_runtime_build_excinfo_struct(void *a, void *b) {
    (void)a; (void)b; ntec_fail("an exception was raised"); return 0;
}
void *numba_unpickle(const char *d, int n, const char *h) {
    (void)d; (void)n; (void)h; ntec_fail("an exception was raised"); return 0;
}
extern void ntec_target(void **p, int64_t *s, int64_t *i, double *f) __asm__("%(symbol)s");
void ntec_entry(void **p, int64_t *s, int64_t *i, double *f) { ntec_target(p, s, i, f); }
"""


class NativeUnavailable(RuntimeError):
    """No native library here (no C compiler, or it did not build; the message says why)."""


def descriptor(signature) -> tuple:
    """
    Return the argument layout of a numba signature: one (kind, detail) per argument.

    Kinds: ``'a'`` array (detail: ndim, dtype name), ``'t'`` tuple of floats (detail: length),
    ``'f'`` float, ``'i'`` integer, ``'b'`` boolean.
    """
    from numba import types  # noqa: PLC0415

    out = []
    for a in signature:
        if isinstance(a, types.Array):
            if a.layout != 'C' or a.ndim > 2:
                raise NativeUnavailable(f'argument type {a} is not a C-contiguous 1-D/2-D array')
            out.append(('a', (a.ndim, str(a.dtype))))
        elif isinstance(a, types.UniTuple) and a.dtype == types.float64:
            out.append(('t', a.count))
        elif isinstance(a, types.BaseTuple) and len(a) == 0:
            out.append(('t', 0))
        elif a == types.float64:
            out.append(('f', None))
        elif a == types.boolean:
            out.append(('b', None))
        elif isinstance(a, types.Integer):
            out.append(('i', None))
        else:
            raise NativeUnavailable(f'argument type {a} has no native form')
    return tuple(out)


def _entry_source(desc: tuple) -> str:
    dtypes = {'float64': 'np.float64', 'int64': 'np.int64', 'bool': 'np.bool_'}
    args, ip, ii, fi = [], 0, 0, 0
    for kind, detail in desc:
        if kind == 'a':
            ndim, dtype = detail
            if dtype not in dtypes:
                raise NativeUnavailable(f'array dtype {dtype} has no native form')
            shape = f'(_s[{2 * ip}],)' if ndim == 1 else f'(_s[{2 * ip}], _s[{2 * ip + 1}])'
            args.append(f'carray(_p[{ip}], {shape}, {dtypes[dtype]})')
            ip += 1
        elif kind == 't':
            args.append('(' + ''.join(f'_f[{fi + j}], ' for j in range(detail)) + ')')
            fi += detail
        elif kind == 'f':
            args.append(f'_f[{fi}]')
            fi += 1
        elif kind == 'i':
            args.append(f'_i[{ii}]')
            ii += 1
        else:
            args.append(f'_i[{ii}] != 0')
            ii += 1
    return 'def entry(_p, _s, _i, _f):\n    _kernel(' + ', '.join(args) + ')\n'


def library_path(kernel_id: str, desc: tuple) -> str:
    """Path of the shared library of a kernel (module name + entry point) for this layout."""
    from . import jit  # noqa: PLC0415

    digest = hashlib.sha256(f'{kernel_id}\0{desc!r}\0{_cpu_id()}'.encode()).hexdigest()[:20]
    return os.path.join(jit.cache_dir(), f'ntec_native_{digest}.so')


def _cpu_id() -> str:
    """Return what the machine code depends on: the CPU model and flags (a shared cache)."""
    try:
        with open('/proc/cpuinfo', encoding='utf-8', errors='replace') as fh:
            lines = [ln for ln in fh if ln.startswith(('model name', 'flags', 'Features'))]
        return ''.join(sorted(set(lines)))
    except OSError:
        import platform  # noqa: PLC0415

        return platform.machine() + platform.processor()


def compiler() -> str | None:
    """Return the C compiler that links the library ($CC or cc), or None."""
    return shutil.which(os.environ.get('CC') or 'cc')


def build(kernel, desc: tuple, path: str) -> str:
    """
    Build the shared library of numba dispatcher ``kernel`` (already compiled for ``desc``).

    Returns ``path``; raises :class:`NativeUnavailable` with the reason when it cannot.
    """
    if os.path.exists(path):
        return path
    cc = compiler()
    if cc is None:
        raise NativeUnavailable('no C compiler (cc or $CC) to link the native kernel')
    import llvmlite.binding as ll  # noqa: PLC0415
    import numba  # noqa: PLC0415
    from numba import carray  # noqa: PLC0415
    from numba import types  # noqa: PLC0415

    ns = {'carray': carray, 'np': np, '_kernel': kernel}
    exec(_entry_source(desc), ns)  # noqa: S102 - generated from the descriptor above
    sig = types.void(
        types.CPointer(types.voidptr),
        types.CPointer(types.int64),
        types.CPointer(types.int64),
        types.CPointer(types.float64),
    )
    try:  # numba's private codegen objects (numba is pinned): any change is "unavailable"
        cf = numba.cfunc(sig, nopython=True, error_model='numpy')(ns['entry'])
        lib = cf._library
        lib._ensure_finalized()
        codegen = lib._codegen
        tm = ll.Target.from_triple(ll.get_process_triple()).create_target_machine(
            cpu=codegen._get_host_cpu_name(),
            features=codegen._tm_features,
            opt=3,
            reloc='pic',
            codemodel='default',
        )
        obj = tm.emit_object(lib._final_module)
        symbol = cf.native_name
    except (AttributeError, TypeError, RuntimeError) as exc:
        raise NativeUnavailable(
            f'numba {numba.__version__} does not expose its code generator as expected ({exc})'
        ) from None
    with tempfile.TemporaryDirectory(prefix='ntec-native-') as tmp:
        o_path = os.path.join(tmp, 'kernel.o')
        c_path = os.path.join(tmp, 'entry.c')
        so_tmp = os.path.join(tmp, 'kernel.so')
        with open(o_path, 'wb') as fh:
            fh.write(obj)
        with open(c_path, 'w', encoding='utf-8') as fh:
            fh.write(STUBS % {'symbol': symbol})
        r = subprocess.run(
            [cc, '-shared', '-fPIC', '-O2', '-o', so_tmp, o_path, c_path, '-lm'],
            capture_output=True,
            text=True,
            check=False,
        )
        if r.returncode != 0:
            why = ' '.join(r.stderr.split())[:300]
            raise NativeUnavailable(f'linking failed: {why}')
        fd, part = tempfile.mkstemp(dir=os.path.dirname(path), prefix='.native-', suffix='.so')
        os.close(fd)
        try:
            shutil.copyfile(so_tmp, part)
            os.chmod(part, 0o755)
            os.replace(part, path)
        finally:
            if os.path.exists(part):
                os.unlink(part)
    return path


class NativeKernel:
    """A loaded library: ``bind(args)`` returns ``run(k0, k1)`` over those arguments."""

    def __init__(self, path: str, desc: tuple):
        self.path = path
        self.desc = desc
        self._lib = ctypes.PyDLL(path)  # holds the GIL: the kernels touch no Python objects
        self._fn = self._lib[ENTRY]
        self._fn.restype = None
        self._fn.argtypes = [ctypes.c_void_p] * 4

    def bind(self, args: tuple):
        """Marshal ``args`` (the loop's arguments after k0, k1) once; returns run(k0, k1)."""
        if len(args) != len(self.desc) - 2:
            raise ValueError(f'{len(args)} arguments for a kernel of {len(self.desc) - 2}')
        ptrs, shapes, ints, floats, keep = [], [], [0, 0], [], []
        dtypes = {'float64': np.float64, 'int64': np.int64, 'bool': np.bool_}
        for (kind, detail), a in zip(self.desc[2:], args):
            if kind == 'a':
                ndim, dtype = detail
                if (
                    not isinstance(a, np.ndarray)
                    or a.ndim != ndim
                    or a.dtype != dtypes[dtype]
                    or not a.flags.c_contiguous
                ):
                    raise TypeError(f'argument {len(keep)}: not a C-contiguous {dtype}[{ndim}]')
                keep.append(a)
                ptrs.append(a.ctypes.data)
                shapes += list(a.shape) + [0] * (2 - ndim)
            elif kind == 't':
                floats += [float(v) for v in a]
            elif kind == 'f':
                floats.append(float(a))
            else:
                ints.append(int(a))
        p = (ctypes.c_void_p * max(1, len(ptrs)))(*ptrs)
        s = np.array(shapes + [0], dtype=np.int64)
        i = np.array(ints, dtype=np.int64)
        f = np.array(floats + [0.0], dtype=np.float64)
        fn = self._fn
        addr = (ctypes.cast(p, ctypes.c_void_p), s.ctypes.data, f.ctypes.data)

        def run(k0: int, k1: int) -> None:
            i[0] = k0
            i[1] = k1
            fn(addr[0], addr[1], i.ctypes.data, addr[2])

        run.keep = (keep, p, s, i, f)  # the buffers live as long as run does
        return run


def load(path: str, desc: tuple) -> NativeKernel:
    """Open a library built by :func:`build`; raises :class:`NativeUnavailable`."""
    try:
        return NativeKernel(path, desc)
    except (OSError, AttributeError) as exc:
        raise NativeUnavailable(f'cannot load {path}: {exc}') from None
