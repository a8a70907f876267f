# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Build the board's sketch with the real Arduino-FOC v2.4.0 firmware as a host executable.

From the upstream tarballs (in the folder ``NT_VENDOR_DIR`` names:
``arduino-foc-2.4.0-src.tar.gz``, ``arduinocore-api-src.tar.gz``), unpacked unmodified, ``g++``
compiles Arduino-FOC's own ``BLDCMotor``, ``FOCMotor``, ``Sensor``, ``CurrentSense``,
``BLDCDriver3PWM``, ``MagneticSensorSPI``, ``InlineCurrentSense``, ``Commander``,
``SimpleFOCDebug``, the low-pass filter, PID, ``foc_utils`` and ``time_utils``, ArduinoCore-API's
``Print``, ``Stream``, ``String`` (and its host ``itoa``/``dtostrf``), the package's host shims
(``host/``: the Arduino functions on the board's clock, the PWM and ADC hooks, the SPI sensor,
a PMSM model, ``Serial`` on a pty, ``main``) and the sketch, which is included as it is from a
translation unit of its own (``firmware/nt_event_control_board/nt_event_control_board.ino`` by
default; variants through the ``-D`` options the sketch honours, or the test-only sketches in
``sketches/``).

Everything lands in ``<checkout>/.firmware_cache/`` (git-ignored; ``NT_FIRMWARE_CACHE_DIR``
moves it) under a key that hashes what
goes into it (tarballs, shims, sketch, options, compiler), so a build runs once and is reused
until one of them changes; the library objects are shared by all sketch variants.

    python test/firmware/build.py [--sketch FILE] [-D NAME[=VALUE] ...]

prints the executable's path (and the build time on stderr).  :func:`skip_reason` says why the
tier cannot run (no tarballs, no compiler); :func:`build` returns the executable.
"""

import argparse
import concurrent.futures
import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import tarfile
import time


HERE = os.path.dirname(os.path.abspath(__file__))
CHECKOUT = os.path.dirname(os.path.dirname(HERE))
HOST = os.path.join(HERE, 'host')
SKETCHES = os.path.join(HERE, 'sketches')
SKETCH = os.path.join(CHECKOUT, 'firmware', 'nt_event_control_board', 'nt_event_control_board.ino')
CACHE = os.environ.get('NT_FIRMWARE_CACHE_DIR', os.path.join(CHECKOUT, '.firmware_cache'))
FOC_TARBALL = 'arduino-foc-2.4.0-src.tar.gz'
API_TARBALL = 'arduinocore-api-src.tar.gz'
FOC_DIR = 'Arduino-FOC-2.4.0'
API_DIR = 'ArduinoCore-API'
FOC_SOURCES = [
    'src/BLDCMotor.cpp',
    'src/common/base_classes/FOCMotor.cpp',
    'src/common/base_classes/Sensor.cpp',
    'src/common/base_classes/CurrentSense.cpp',
    'src/common/foc_utils.cpp',
    'src/common/lowpass_filter.cpp',
    'src/common/pid.cpp',
    'src/common/time_utils.cpp',
    'src/communication/Commander.cpp',
    'src/communication/SimpleFOCDebug.cpp',
    'src/drivers/BLDCDriver3PWM.cpp',
    'src/sensors/MagneticSensorSPI.cpp',
    'src/current_sense/InlineCurrentSense.cpp',
]
API_SOURCES = [
    'api/Print.cpp',
    'api/Stream.cpp',
    'api/String.cpp',
    'test/src/itoa.cpp',
    'test/src/dtostrf.cpp',
]
HOST_SOURCES = ['host_board.cpp', 'host_arduino.cpp', 'host_motor.cpp']
CXX = os.environ.get('CXX', 'g++')
CXXFLAGS = ['-std=gnu++17', '-O2', '-g0', '-fno-strict-aliasing', '-DHOST']
EXE = 'nt_event_control_board_host'


def vendor_dir() -> str:
    """Return the folder of the upstream tarballs (``NT_VENDOR_DIR``; '' when unset)."""
    return os.environ.get('NT_VENDOR_DIR', '')


def skip_reason():
    """Return why the real-firmware build cannot be made, or None."""
    vendor = vendor_dir()
    if not vendor:
        return (
            'the real-firmware tier needs the upstream tarballs: set NT_VENDOR_DIR to the folder '
            f'with {FOC_TARBALL} and {API_TARBALL}'
        )
    for name in (FOC_TARBALL, API_TARBALL):
        if not os.path.isfile(os.path.join(vendor, name)):
            return (
                f'the real-firmware tier needs {name} in {vendor} '
                '(set NT_VENDOR_DIR to the folder with the upstream tarballs)'
            )
    if shutil.which(CXX) is None:
        return f'the real-firmware tier needs a C++ compiler ({CXX!r} not found; set CXX)'
    return None


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, str) and os.path.isfile(part):
            with open(part, 'rb') as fh:
                h.update(fh.read())
        else:
            h.update(repr(part).encode())
        h.update(b'\0')
    return h.hexdigest()[:16]


def _compiler_id() -> str:
    out = subprocess.run([CXX, '--version'], capture_output=True, text=True, check=True)
    return out.stdout.splitlines()[0]


def _shim_files():
    return sorted(os.path.join(HOST, f) for f in os.listdir(HOST))


def _unpack(vendor: str) -> str:
    tarballs = [os.path.join(vendor, n) for n in (FOC_TARBALL, API_TARBALL)]
    src = os.path.join(CACHE, 'src-' + _digest(*tarballs))
    if not os.path.isdir(src):
        tmp = src + '.tmp'
        shutil.rmtree(tmp, ignore_errors=True)
        os.makedirs(tmp)
        for t in tarballs:
            with tarfile.open(t) as tar:
                tar.extractall(tmp, filter='data')
        os.replace(tmp, src)
    return src


def _includes(src: str) -> list:
    return [
        '-I', HOST,
        '-I', os.path.join(src, API_DIR),
        '-I', os.path.join(src, FOC_DIR, 'src'),
    ]  # fmt: skip


def _compile(args):
    cmd, out = args
    if not os.path.isfile(out):
        r = subprocess.run(cmd + ['-o', out + '.tmp'], capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"compiling failed: {' '.join(cmd)}\n{r.stderr}")
        os.replace(out + '.tmp', out)
    return out


def build(sketch: str = SKETCH, defines=(), jobs: int = 2) -> str:
    """Build (or find in the cache) the host executable of ``sketch``; return its path."""
    reason = skip_reason()
    if reason:
        raise RuntimeError(reason)
    os.makedirs(CACHE, exist_ok=True)
    with open(os.path.join(CACHE, 'lock'), 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one build at a time (parallel test processes)
        src = _unpack(vendor_dir())
        inc = _includes(src)
        cc = _compiler_id()
        # the upstream objects depend on the tarballs and the core headers only, the host's on
        # all of the shims: a change of a shim's .cpp does not rebuild the library
        # Arduino-FOC's own options (SIMPLEFOC_*) are the library's as well as the sketch's
        defines = sorted(defines)
        lib_flags = CXXFLAGS + [f'-D{d}' for d in defines if d.startswith('SIMPLEFOC_')]
        headers = [os.path.join(HOST, f) for f in ('Arduino.h', 'SPI.h', 'Wire.h')]
        lib = os.path.join(CACHE, 'lib-' + _digest(src, cc, lib_flags, *headers))
        host = os.path.join(CACHE, 'host-' + _digest(src, cc, lib_flags, *_shim_files()))
        lib_key = _digest(lib, host)
        tasks = []
        for base, rels, out_dir, warn in (
            (os.path.join(src, FOC_DIR), FOC_SOURCES, lib, ['-w']),
            (os.path.join(src, API_DIR), API_SOURCES, lib, ['-w']),
            (HOST, HOST_SOURCES, host, ['-Wall', '-Wextra']),
        ):
            os.makedirs(out_dir, exist_ok=True)
            for rel in rels:
                path = os.path.join(base, rel)
                out = os.path.join(out_dir, os.path.basename(path).replace('.cpp', '.o'))
                tasks.append(([CXX, *lib_flags, *warn, *inc, '-c', path], out))
        sketch = os.path.abspath(sketch)
        deps = [sketch]
        if sketch.endswith('.cpp'):  # a test sketch that includes the package's sketch
            deps.append(SKETCH)
        key = _digest(lib_key, defines, sketch, *deps)
        out_dir = os.path.join(CACHE, 'bin-' + key)
        exe = os.path.join(out_dir, EXE)
        if os.path.isfile(exe):
            return exe
        os.makedirs(out_dir, exist_ok=True)
        unit = os.path.join(out_dir, 'sketch.cpp')
        with open(unit, 'w') as fh:
            fh.write(f'#include "{sketch}"\n#include "sketch_glue.h"\n')
        flags = [f'-D{d}' for d in defines]
        sketch_o = os.path.join(out_dir, 'sketch.o')
        tasks.append(([CXX, *CXXFLAGS, '-w', *flags, *inc, '-I', SKETCHES, '-c', unit], sketch_o))
        with concurrent.futures.ThreadPoolExecutor(max(1, jobs)) as pool:
            objects = list(pool.map(_compile, tasks))
        r = subprocess.run(
            [CXX, *objects, '-o', exe + '.tmp', '-lm'], capture_output=True, text=True
        )
        if r.returncode != 0:
            raise RuntimeError(f'linking failed:\n{r.stderr}')
        os.replace(exe + '.tmp', exe)
        return exe


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--sketch', default=SKETCH, help='the sketch (.ino, or a test sketch .cpp)')
    ap.add_argument('-D', dest='defines', action='append', default=[], metavar='NAME[=VALUE]')
    ap.add_argument('--jobs', type=int, default=2, help='parallel compiler processes')
    args = ap.parse_args(argv)
    reason = skip_reason()
    if reason:
        print(f'skipped: {reason}', file=sys.stderr)
        return 2
    t0 = time.monotonic()
    exe = build(args.sketch, args.defines, args.jobs)
    print(f'built in {time.monotonic() - t0:.2f} s', file=sys.stderr)
    print(exe)
    return 0


if __name__ == '__main__':
    sys.exit(main())
