#!/usr/bin/env bash
# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
# The one command that sets up and runs the tests:
#   1. scripts/setup_env.sh            (create/refresh .venv, idempotent)
#   1b. the ROS 2 tools underlay       .ros_underlay/ (when NT_VENDOR_DIR has their sources)
#   2. colcon build of this package    into .colcon/{build,install,log}
#      and a check of what got installed
#   3. pytest on test/                 (extra arguments are passed to pytest), with line
#      coverage of the package measured in every process, subprocesses included: the traced
#      pass on NT_TEST_WORKERS pytest-xdist workers, then the tests marked realtime alone
#   4. the coverage report per module; on a full run (no pytest arguments) the run fails when
#      the total is below the floor (.coveragerc, fail_under)
#
# Usage: scripts/run_tests.sh [pytest args...]
# Environment:
#   NT_SKIP_COLCON=1   skip step 2 (quicker local iteration on the tests)
#   NT_COVERAGE=0      do not measure coverage (steps 3-4 without it)
#   NT_SKIP_DOCS=1     skip the docs build (sphinx-build -W -n of doc/, before the tests)
#   NT_VENDOR_DIR=DIR  where ros2-python-tools-src.tar.gz and build_underlay.sh are
#                      (unset: those test tiers skip); NT_ROS_UNDERLAY=DIR uses a built underlay
#   NT_TEST_WORKERS=N  pytest-xdist workers of the first pass (default 2, one per core of the CI
#                      machine; 1 when the arguments name one test path; 1 runs it in the pytest
#                      process itself, e.g. for --pdb or -s)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

PKG=nt_event_control
VENV="$ROOT/.venv"
COLCON_DIR="$ROOT/.colcon"
PREFIX="$COLCON_DIR/install/$PKG"

log() { printf '[run_tests] %s\n' "$*" >&2; }
# CPU seconds of the finished child processes of this script (user + system, /proc/PID/stat)
child_cpu_s() {
    local st
    read -r -a st < /proc/$$/stat
    echo $(((st[15] + st[16]) / $(getconf CLK_TCK)))
}
# "<phase>: N s (M s CPU)" since the previous phase ended: wall time and the CPU time of the
# processes it waited for, per step, in the log (the CPU time is what a loaded machine inflates
# least)
LAP=$SECONDS
LAP_CPU=$(child_cpu_s)
T0=$SECONDS
phase() {
    local cpu
    cpu=$(child_cpu_s)
    log "$1: $((SECONDS - LAP)) s ($((cpu - LAP_CPU)) s CPU)"
    LAP=$SECONDS
    LAP_CPU=$cpu
}
die() { printf '[run_tests] ERROR: %s\n' "$*" >&2; exit 1; }

"$ROOT/scripts/setup_env.sh"
phase "setup_env"

# Make the venv the active Python for everything below (colcon runs setup.py
# with the python it is installed in; PATH matters for subprocesses of tests).
export VIRTUAL_ENV="$VENV"
export PATH="$VENV/bin:$PATH"
# The ros_wheels_bootstrapper .pth re-execs python once to put this venv's
# ROS libraries on LD_LIBRARY_PATH; a guard inherited from another venv's
# python would skip that.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
# One compiled-kernel cache for the whole run, inside the checkout (always writable here; a home
# directory may not be, and then every process would compile the kernels anew into a private
# directory: seconds each, minutes under the coverage tracer).  test/conftest.py fills it once.
export NT_EVENT_CONTROL_CACHE_DIR="${NT_EVENT_CONTROL_CACHE_DIR:-$ROOT/.jit_cache}"
# Keep DDS discovery on the loopback interface unless the caller chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

# The ROS 2 command line tools (launch, launch_ros, ros2cli, sros2) for test/test_launch.py and
# test/test_ros2_commands.py: colcon-built from their sources in NT_VENDOR_DIR (.ci/run sets
# it) over this venv, once, into .ros_underlay/<tarball sha256>-py<X.Y>/ (kept
# between runs like the kernel cache; built again for a new tarball, Python or venv).  Without
# the tarball those tests skip and say how to run them (test/ros_tools.py).
VENDOR_DIR="${NT_VENDOR_DIR:-}"
TOOLS_TAR="$VENDOR_DIR/ros2-python-tools-src.tar.gz"
if [[ -z "${NT_ROS_UNDERLAY:-}" && -n "$VENDOR_DIR" && -f "$TOOLS_TAR" && -f "$VENDOR_DIR/build_underlay.sh" ]]; then
    pyxy="$("$VENV/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
    UNDERLAY="$ROOT/.ros_underlay/$(sha256sum "$TOOLS_TAR" | cut -c1-12)-py$pyxy"
    venv_id="$(stat -c '%i %Y' "$VENV/pyvenv.cfg")"
    if [[ "$(cat "$UNDERLAY/.built_for" 2>/dev/null)" != "$venv_id" ]]; then
        log "ROS 2 tools underlay: building into ${UNDERLAY#"$ROOT"/}/ (build_underlay.sh)"
        rm -rf "$ROOT/.ros_underlay"
        mkdir -p "$ROOT/.ros_underlay"
        if ! bash "$VENDOR_DIR/build_underlay.sh" "$VENV" "$UNDERLAY" "$TOOLS_TAR" \
                > "$ROOT/.ros_underlay/build.log" 2>&1; then
            cat "$ROOT/.ros_underlay/build.log" >&2
            die "the ROS 2 tools underlay did not build"
        fi
        echo "$venv_id" > "$UNDERLAY/.built_for"
        phase "ROS 2 tools underlay build"
    else
        log "ROS 2 tools underlay: ${UNDERLAY#"$ROOT"/}/ (cached)"
    fi
    export NT_ROS_UNDERLAY="$UNDERLAY"
else
    log "ROS 2 tools underlay: not built (no $TOOLS_TAR); the launch and ros2 CLI tests skip"
fi

if [[ "${NT_SKIP_COLCON:-0}" != "1" ]]; then
    log "colcon build ($PKG) into ${COLCON_DIR#"$ROOT"/}/"
    rm -rf "$COLCON_DIR/build" "$COLCON_DIR/install"
    mkdir -p "$COLCON_DIR"
    # --paths names the package directly (no recursive crawl; the venv holds
    # share/*/package.xml files of the ROS wheels).  .colcon/ and .venv/ get
    # COLCON_IGNORE markers anyway, in case someone runs --base-paths . here.
    touch "$COLCON_DIR/COLCON_IGNORE"
    if ! "$VENV/bin/colcon" --log-base "$COLCON_DIR/log" build \
            --paths "$ROOT" \
            --build-base "$COLCON_DIR/build" \
            --install-base "$COLCON_DIR/install" \
            --event-handlers console_direct- \
            > "$COLCON_DIR/build.out" 2>&1; then
        cat "$COLCON_DIR/build.out" >&2
        pkg_log="$COLCON_DIR/log/latest_build/$PKG/stdout_stderr.log"
        if [[ -f "$pkg_log" ]]; then
            printf -- '--- %s\n' "$pkg_log" >&2
            cat "$pkg_log" >&2
        fi
        die "colcon build failed"
    fi

    missing=()
    for exe in plant observer controller sim offline bridge simplefoc_sim recorder composed composed_bridge; do
        [[ -x "$PREFIX/lib/$PKG/$exe" ]] || missing+=("lib/$PKG/$exe (executable)")
    done
    [[ -f "$PREFIX/share/$PKG/package.xml" ]] || missing+=("share/$PKG/package.xml")
    for f in config/pmsm.yaml config/simplefoc.yaml launch/nt_event_control.launch.py launch/composed.launch.py \
        launch/simplefoc_bridge.launch.py security/nt_event_control.policy.xml; do
        [[ -f "$PREFIX/share/$PKG/$f" ]] || missing+=("share/$PKG/$f")
    done
    [[ -f "$PREFIX/share/ament_index/resource_index/packages/$PKG" ]] \
        || missing+=("share/ament_index/resource_index/packages/$PKG")
    if ((${#missing[@]})); then
        for m in "${missing[@]}"; do
            printf '[run_tests]   missing from %s: %s\n' "$PREFIX" "$m" >&2
        done
        die "colcon install of $PKG is incomplete"
    fi
    # The console scripts must run with the venv's python (it has rclpy).
    shebang="$(head -n1 "$PREFIX/lib/$PKG/plant")"
    [[ "$shebang" == "#!$VENV/bin/python"* ]] \
        || die "unexpected shebang in lib/$PKG/plant: '$shebang' (want #!$VENV/bin/python)"
    log "colcon install OK: lib/$PKG/{plant,observer,controller,sim,offline,bridge,simplefoc_sim,recorder,composed,composed_bridge}, share/$PKG/{package.xml,config,launch,security}, ament index marker"
    phase "colcon build and install check"

    # Expose the install to the tests (PYTHONPATH, AMENT_PREFIX_PATH), as
    # sourcing install/setup.sh would; the source tree still comes first on
    # sys.path because pytest is run with "python -m" from the repo root.
    set +u
    COLCON_CURRENT_PREFIX="$COLCON_DIR/install" . "$COLCON_DIR/install/setup.sh"
    set -u
    export NT_EVENT_CONTROL_INSTALL_PREFIX="$PREFIX"
    # colcon install base for test/test_installed_processes.py (skipped when unset)
    export NT_INSTALL_PREFIX="$ROOT/.colcon/install"
fi

# The docs (doc/: Sphinx + MyST): warnings are errors, and with -n a broken internal link, anchor
# or image is one too, so the build is the internal link check (no network needed; outside
# addresses are not checked).  NT_SKIP_DOCS=1 skips it.
if [[ "${NT_SKIP_DOCS:-0}" != "1" ]]; then
    log "docs: sphinx-build -W --keep-going -n -b html doc"
    "$VENV/bin/python" -m sphinx -W --keep-going -n -q -b html doc "$COLCON_DIR/doc/html" \
        || die "the docs build failed (warnings are errors; see above)"
    phase "docs build"
fi

# The real-firmware tier's host build (test/firmware/build.py; cached in .firmware_cache/, so
# only the first run compiles; the tests build their sketch variants the same way): built here so
# that its time is a phase of its own.  Skipped with the reason without the upstream tarballs.
if "$VENV/bin/python" test/firmware/build.py > /dev/null; then
    phase "real-firmware host build"
fi

COV_DIR="$ROOT/.coverage_data"
if [[ "${NT_COVERAGE:-1}" != "0" ]]; then
    # coverage's .pth hook starts measuring in every venv python that sees these variables
    rm -rf "$COV_DIR"
    mkdir -p "$COV_DIR"
    export COVERAGE_PROCESS_START="$ROOT/.coveragerc"
    export COVERAGE_FILE="$COV_DIR/.coverage"
    # Python 3.12+: coverage's sys.monitoring core (measured on the kernel-equality tests: 12.8 s
    # of CPU against 23.8 s with the default tracer, 11.5 s without coverage; the same lines
    # counted).  Not in .coveragerc: on 3.11 every process would warn that it is not available.
    if [[ -z "${COVERAGE_CORE:-}" ]] \
        && "$VENV/bin/python" -c 'import sys; sys.exit(sys.version_info < (3, 12))'; then
        export COVERAGE_CORE=sysmon
    fi
fi

# test/ unless the arguments name test paths themselves (options like -k still default to test/)
targets=(test/)
paths=0
for a in "$@"; do
    if [[ -e "${a%%::*}" ]]; then
        targets=()
        paths=$((paths + 1))
    fi
done
# one named test file or test: one worker (a second would only start up and wait)
default_workers=2
((paths == 1)) && default_workers=1
workers="${NT_TEST_WORKERS:-$default_workers}"
[[ "$workers" =~ ^[1-9][0-9]*$ ]] || die "NT_TEST_WORKERS must be a whole number >= 1, got '$workers'"
xdist=()
if ((workers > 1)); then
    # --dist loadfile: a file's tests stay on one worker, so a module fixture is built once; each
    # worker keeps to its own DDS domain ids (test/domains.py).  The kernel cache is filled by the
    # pytest_sessionstart of the main process (test/conftest.py) before the workers start.
    # --max-worker-restart 0: a worker that dies (a crash in a test) fails the run at once and
    # names the test; with restarts, pytest-xdist 3.8's loadfile scheduler can wait forever for
    # the replacement (pytest-dev/pytest-xdist#784, pytest-dev/pytest-xdist#1378)
    xdist=(-n "$workers" --dist loadfile --max-worker-restart 0)
fi
pyver="$("$VENV/bin/python" -c 'import platform; print(platform.python_version())')"
cov_text=off
[[ -n "${COVERAGE_PROCESS_START:-}" ]] && cov_text="core ${COVERAGE_CORE:-default}"
log "pytest test/ (first pass: all but the realtime tests, $workers worker(s), Python $pyver, coverage $cov_text)"
set +e
# Tests marked "realtime" judge a Python loop that must keep a real-time rate (the 2 kHz bridge
# loop over a pty); coverage's tracer slows such a loop 2-3x and they fail for that alone, so they
# run in a second pass with coverage off, and alone: nothing else runs beside them.  An empty pass
# (exit 5) is fine.
"$VENV/bin/python" -m pytest -q --durations=25 "${xdist[@]}" -m "not realtime" "${targets[@]}" "$@"
rc=$?
phase "first pass"
log "pytest test/ (realtime pass, alone, no coverage)"
(
    unset COVERAGE_PROCESS_START COVERAGE_FILE
    "$VENV/bin/python" -m pytest -q --durations=10 -m realtime "${targets[@]}" "$@"
)
rt_rc=$?
phase "realtime pass"
if ((rt_rc != 0 && rt_rc != 5)) || ((rc == 5 && rt_rc == 0)); then
    rc=$rt_rc
fi
set -e
if [[ "${NT_COVERAGE:-1}" != "0" ]]; then
    unset COVERAGE_PROCESS_START
    "$VENV/bin/python" -m coverage combine --quiet --keep --data-file="$COV_DIR/.coverage" "$COV_DIR"
    floor=()
    if (($# == 0)); then
        log "line coverage over the whole suite (floor from .coveragerc)"
    else
        log "line coverage of this partial run (the floor applies to the full suite only)"
        floor=(--fail-under=0)
    fi
    set +e
    "$VENV/bin/python" -m coverage report --data-file="$COV_DIR/.coverage" "${floor[@]}"
    cov_rc=$?
    set -e
    phase "coverage combine and report"
    if ((rc == 0 && cov_rc == 2)); then
        die "line coverage is below the floor (fail_under in .coveragerc)"
    elif ((cov_rc != 0 && cov_rc != 2)); then
        die "coverage report failed (exit $cov_rc)"
    fi
fi
log "run_tests.sh: $((SECONDS - T0)) s in all ($(child_cpu_s) s CPU)"
case "$rc" in
    0) ;;
    5) die "pytest collected no tests (exit 5): CI must not pass without tests" ;;
    *) die "pytest failed (exit $rc)" ;;
esac
