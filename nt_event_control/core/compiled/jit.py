# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Compile the per-sample kernels with numba, with the compiled code cached on disk.

Source text -- :mod:`..kernels` as it is, and the model-specific functions that :mod:`.codegen`
generates from the sympy expressions -- is written once to a file named by its hash in the
cache directory and imported from there; every function in it is compiled with
``numba.njit(cache=True)``, so numba keeps the machine code beside that file and the next
process loads it instead of compiling (seconds cold, a fraction of a second cached).

**Where the cache goes.**  Not beside the installed package: a colcon install prefix (or a
system site-packages) may not be writable.  It goes to ``$NT_EVENT_CONTROL_CACHE_DIR`` when
set, else ``$XDG_CACHE_HOME/nt_event_control`` (``~/.cache/nt_event_control``), in a
sub-directory per Python and numba version.  When that is not writable a private temporary
directory is used for this process (compiled again next time) and a warning says so.

**Without numba** (not installed, or ``NT_EVENT_CONTROL_JIT=0``) the core calls the same
functions as plain Python, the whole-run loop included (:func:`load` with ``python=True``: the
same text without the compiling footer); ``test/test_core_equality.py`` checks that both give
the same run.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.util
import json
import os
import shutil
import sys
import tempfile
import threading
import warnings


ENV_DISABLE = 'NT_EVENT_CONTROL_JIT'
ENV_CACHE_DIR = 'NT_EVENT_CONTROL_CACHE_DIR'

_lock = threading.RLock()
_state: dict = {}


class JitUnavailable(RuntimeError):
    """The compiled path cannot be used here (the reason is the message)."""


def _numba():
    """Return the numba module, or None when it is missing or disabled."""
    if 'numba' not in _state:
        mod = None
        if not disabled_by_env():
            try:
                import numba as mod  # noqa: PLC0415 - optional, heavy
            except ImportError as exc:  # pragma: no cover - numba is a pinned dependency
                warn_once(f'numba is not importable ({exc}); running the kernels as plain Python')
                mod = None
        _state['numba'] = mod
    return _state['numba']


def disabled_by_env() -> bool:
    """Return whether ``NT_EVENT_CONTROL_JIT`` turns the compiled path off."""
    return os.environ.get(ENV_DISABLE, '1').strip().lower() in ('0', 'false', 'no', 'off')


def numba_version() -> str:
    """Return numba's version ('0' without it), without importing numba when it is not loaded."""
    if 'numba' in _state:
        nb = _state['numba']
        return nb.__version__ if nb is not None else '0'
    if disabled_by_env():
        return '0'
    if 'numba' in sys.modules:
        return sys.modules['numba'].__version__
    spec = importlib.util.find_spec('numba')
    if spec is None or not spec.origin:
        return '0'
    # numba's own record of its version (numba/_version.py, versioneer), without importing it
    # (importlib.metadata alone costs more than a tenth of a second)
    try:
        with open(
            os.path.join(os.path.dirname(spec.origin), '_version.py'), encoding='utf-8'
        ) as fh:
            text = fh.read()
        start = text.index("'''", text.index('version_json')) + 3
        end = text.index("'''", start)
        return json.loads(text[start:end])['version']
    except (OSError, ValueError, KeyError):
        from importlib import metadata  # noqa: PLC0415

        try:
            return metadata.version('numba')
        except metadata.PackageNotFoundError:
            return '0'


def enabled() -> bool:
    """Return whether the compiled path is available (numba importable, not disabled)."""
    return _numba() is not None


def wanted(compiled) -> bool:
    """
    Return whether an object should try the compiled path.

    ``compiled``: None (default) -- when numba is available; True -- required (errors if not);
    False -- the same functions as plain Python.
    """
    if compiled is False:
        return False
    if compiled and not enabled():
        raise JitUnavailable(
            f'compiled path requested but numba is not available (or {ENV_DISABLE}=0)'
        )
    return enabled()


def compile_errors() -> tuple:
    """Exception types that mean "this code does not compile" (numba's, and bad source)."""
    errors = (JitUnavailable, SyntaxError)
    nb = _numba()
    if nb is not None:
        errors = errors + (nb.core.errors.NumbaError,)
    return errors


def attempt(build, compiled, what: str) -> bool:
    """
    Run ``build()`` (generate, compile, warm up); on failure fall back to plain Python.

    Falling back warns once with the reason; with ``compiled=True`` it raises instead.
    """
    try:
        build()
        return True
    except compile_errors() as exc:
        reason = ' '.join(f'{type(exc).__name__}: {exc}'.split())[:400]
    if compiled:
        raise JitUnavailable(f'{what}: {reason}')
    warn_once(f'{what}: compiled path unavailable, running the kernels as plain Python ({reason})')
    return False


def warn_once(message: str) -> None:
    seen = _state.setdefault('warned', set())
    if message not in seen:
        seen.add(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def _writable(path: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix='.probe-', delete=True)
        probe.close()
        return True
    except OSError:
        return False


def cache_dir() -> str:
    """Directory of the generated sources and numba's cache (see the module docstring)."""
    with _lock:
        if 'cache_dir' in _state:
            return _state['cache_dir']
        version = f'py{sys.version_info[0]}{sys.version_info[1]}-numba{numba_version()}'
        base = os.environ.get(ENV_CACHE_DIR)
        if not base:
            xdg = os.environ.get('XDG_CACHE_HOME') or os.path.join(
                os.path.expanduser('~'), '.cache'
            )
            base = os.path.join(xdg, 'nt_event_control')
        path = os.path.join(base, version)
        if not _writable(path):
            tmp = tempfile.mkdtemp(prefix='nt_event_control-jit-')
            atexit.register(shutil.rmtree, tmp, True)
            warn_once(
                f'compiled-kernel cache {path} is not writable; using {tmp} for this process '
                f'(kernels are compiled again next time; set {ENV_CACHE_DIR} to a writable '
                'directory to keep them)'
            )
            path = tmp
        _state['cache_dir'] = path
        return path


def _write_once(path: str, text: str) -> None:
    """Create ``path`` with ``text`` atomically, unless it exists (concurrent processes agree)."""
    if os.path.exists(path):
        return
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix='.gen-', suffix='.py')
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        try:
            os.link(tmp, path)  # fails if another process won the race: its file is the same
        except FileExistsError:
            pass
        except OSError:  # no hard links here
            if not os.path.exists(path):
                os.replace(tmp, path)
                tmp = None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def module_name(kind: str, source: str) -> str:
    """Return the importable name of a generated module: its kind and its source's hash."""
    nb = _numba()
    nb_version = nb.__version__ if nb else ''
    digest = hashlib.sha256(f'{sys.version}\0{nb_version}\0{source}'.encode()).hexdigest()[:20]
    return f'ntec_{kind}_{digest}'


HEADER = (
    '# Generated by nt_event_control.core (jit.py, codegen.py) from the project source: do not\n'
    '# edit. Named by the hash of its text; numba caches its machine code in __pycache__/.\n'
)
FOOTER = (
    '\n\nimport numba as _numba\n'
    'for _name in _JIT_FUNCTIONS:\n'
    '    globals()[_name] = _numba.njit(\n'
    '        cache=True, nogil=True, error_model="numpy",\n'
    '        inline="never" if _name in _JIT_ENTRY_POINTS else "always",\n'
    '        **_JIT_OPTIONS,\n'
    '    )(globals()[_name])\n'
)
PYTHON_FOOTER = '\n# run as plain Python: the same functions, not compiled\n'


def jit_options() -> dict:
    """
    Extra numba options: without its runtime's reference counting, when numba offers that.

    The kernels allocate nothing (every array comes from Python), and counting references to
    the array arguments of each per-sample call (atomic operations) took about two thirds of a
    whole run's time (430 -> 150 ns per sample).  ``_nrt`` is numba's own (private) target
    option; numba is pinned, and without the option the kernels run the same, slower.
    """
    nb = _numba()
    try:
        from numba.core.cpu import CPUTargetOptions  # noqa: PLC0415
    except ImportError:  # pragma: no cover - a numba without it
        return {}
    return {'_nrt': False} if nb is not None and hasattr(CPUTargetOptions, '_nrt') else {}


def load(kind: str, body: str, functions: list[str], entry_points=(), python: bool = False):
    """
    Import the generated module whose text is ``body`` with ``functions`` compiled by numba.

    Functions compile lazily (on first call) or are loaded from the disk cache.  Numba inlines
    every function into its compiled callers except the ``entry_points`` (what Python calls:
    the per-sample steps and the loops): inlining the small helpers makes the loop ~30 %
    faster, inlining everything would double the first compilation for nothing more.  Raises
    :class:`JitUnavailable` without numba.

    ``python``: the same text without the compiling footer, imported as plain Python (a module
    of its own name, so both can live in one process); needs no numba.
    """
    if not python and not enabled():
        raise JitUnavailable('numba is not available')
    text = (
        HEADER
        + body
        + f'\n\n_JIT_FUNCTIONS = {sorted(set(functions))!r}\n'
        + f'_JIT_ENTRY_POINTS = {sorted(set(entry_points))!r}\n'
        + (PYTHON_FOOTER if python else f'_JIT_OPTIONS = {jit_options()!r}\n' + FOOTER)
    )
    name = module_name(kind + ('_py' if python else ''), text)
    with _lock:
        mod = sys.modules.get(name)
        if mod is not None:
            return mod
        path = os.path.join(cache_dir(), name + '.py')
        _write_once(path, text)
        return _import(name, path)


def load_named(name: str, text: str):
    """Import a generated module by its name and full text (as another process wrote it)."""
    with _lock:
        mod = sys.modules.get(name)
        if mod is not None:
            return mod
        if FOOTER in text and not enabled():
            raise JitUnavailable('numba is not available')
        path = os.path.join(cache_dir(), name + '.py')
        _write_once(path, text)
        return _import(name, path)


def module_text(module) -> str:
    """Full text of a generated module (what :func:`load_named` needs elsewhere)."""
    texts = _state.setdefault('texts', {})
    if module.__name__ not in texts:
        with open(module.__file__, encoding='utf-8') as fh:
            texts[module.__name__] = fh.read()
    return texts[module.__name__]


def _import(name: str, path: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[name]
        raise
    return mod


def kernel_source(module) -> str:
    """Source text of a kernel module of this package (its .py file must be installed)."""
    path = getattr(module, '__file__', None)
    if not path or not path.endswith('.py') or not os.path.exists(path):
        raise JitUnavailable(f'the source of {module.__name__} is not installed')
    with open(path, encoding='utf-8') as fh:
        return fh.read()


def generic_kernels(python: bool = False):
    """Return :mod:`..kernels` compiled (one module for every model), or as Python (``python``)."""
    from .. import kernels  # noqa: PLC0415

    key = 'generic_py' if python else 'generic'
    with _lock:
        if key not in _state:
            src = generic_source()
            names = [n for n, v in vars(kernels).items() if callable(v) and not n.startswith('_')]
            _state[key] = load('kernels', src, names, kernels.ENTRY_POINTS, python)
        return _state[key]


def generic_source() -> str:
    """Return :mod:`..layouts` and :mod:`..kernels` as one text: the generic module's source."""
    from .. import kernels  # noqa: PLC0415
    from .. import layouts  # noqa: PLC0415

    return kernel_source(layouts) + '\n\n' + kernel_source(kernels)


def stats(module) -> dict:
    """Numba cache hits and misses (compilations) of a generated module's functions so far."""
    hits = misses = 0
    for name in getattr(module, '_JIT_FUNCTIONS', ()):
        st = getattr(getattr(module, name), 'stats', None)
        if st is not None:
            hits += sum(st.cache_hits.values())
            misses += sum(st.cache_misses.values())
    return {'kernels_from_cache': hits, 'kernels_compiled': misses}
