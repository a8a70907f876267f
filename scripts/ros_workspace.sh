#!/usr/bin/env bash
# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
# Build and test this package in a colcon workspace, as a ROS 2 user does:
#   1. WORKSPACE/src/nt_event_control -> this checkout (symlink)
#   2. rosdep install --from-paths src --ignore-src -y --simulate: every key of package.xml must
#      resolve (on Jazzy's platform, ubuntu:noble, unless NT_ROSDEP_OS says otherwise)
#   3. colcon build
#   4. colcon test (pytest on test/, the same suite; NT_COLCON_PYTEST_ARGS narrows it, e.g.
#      "test/test_launch.py"), then colcon test-result --verbose
#
# Usage: scripts/ros_workspace.sh [WORKSPACE]     (default: a new temporary directory)
# Environment:
#   NT_ROSDISTRO_DIR=DIR   a local checkout of ros/rosdistro: rosdep reads its rosdep/*.yaml and
#                          jazzy/distribution.yaml (offline); without it rosdep uses its
#                          configured sources (rosdep init; network)
#   NT_ROSDEP_OS=OS:VER    the platform rosdep resolves for (default ubuntu:noble)
#   NT_COLCON_PYTEST_ARGS  pytest arguments for colcon test (default: the whole test/)
#   NT_SKIP_ROSDEP=1, NT_SKIP_COLCON_TEST=1: skip step 2 or 4
# The venv .venv must have been set up (scripts/setup_env.sh); for the launch and ros2 CLI tests,
# set NT_ROS_UNDERLAY or NT_VENDOR_DIR as for scripts/run_tests.sh (test/ros_tools.py).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PKG=nt_event_control
VENV="$ROOT/.venv"
WS="${1:-$(mktemp -d "${TMPDIR:-/tmp}/nt_ws.XXXXXX")}"
mkdir -p "$WS/src"
WS="$(cd "$WS" && pwd)"
log() { printf '[ros_workspace] %s\n' "$*" >&2; }
die() { printf '[ros_workspace] ERROR: %s\n' "$*" >&2; exit 1; }
export PATH="$VENV/bin:$PATH"
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
export NT_EVENT_CONTROL_CACHE_DIR="${NT_EVENT_CONTROL_CACHE_DIR:-$ROOT/.jit_cache}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
[[ -n "${NT_VENDOR_DIR:-}" ]] && export NT_VENDOR_DIR  # src/ is a symlink: the tests read it, not a relative path
ln -sfn "$ROOT" "$WS/src/$PKG"
log "workspace $WS (src/$PKG -> checkout)"
cd "$WS"

if [[ "${NT_SKIP_ROSDEP:-0}" != "1" ]]; then
    export ROS_HOME="$WS/.ros"  # rosdep's cache, not the user's
    if [[ -n "${NT_ROSDISTRO_DIR:-}" ]]; then
        d="$(cd "$NT_ROSDISTRO_DIR" && pwd)"
        mkdir -p "$WS/rosdep/sources.list.d"
        printf 'yaml file://%s/rosdep/base.yaml\nyaml file://%s/rosdep/python.yaml\n' "$d" "$d" \
            > "$WS/rosdep/sources.list.d/20-default.list"
        # the index with jazzy only, read from the checkout (no distribution cache download)
        printf '%%YAML 1.1\n---\ndistributions:\n  jazzy:\n    distribution: [file://%s/jazzy/distribution.yaml]\n    distribution_status: active\n    distribution_type: ros2\n    python_version: 3\ntype: index\nversion: 4\n' \
            "$d" > "$WS/rosdep/index-v4.yaml"
        export ROSDEP_SOURCE_PATH="$WS/rosdep/sources.list.d"
        export ROSDISTRO_INDEX_URL="file://$WS/rosdep/index-v4.yaml"
    fi
    log "rosdep update (rosdistro jazzy)"
    rosdep update --rosdistro jazzy > "$WS/rosdep_update.log" 2>&1 \
        || { cat "$WS/rosdep_update.log" >&2; die "rosdep update failed"; }
    os_arg=(--os "${NT_ROSDEP_OS:-ubuntu:noble}")
    log "rosdep install --from-paths src --ignore-src -y --simulate ${os_arg[*]}"
    set +e
    ROS_DISTRO=jazzy rosdep install --from-paths src --ignore-src -y --simulate --rosdistro jazzy \
        "${os_arg[@]}" > "$WS/rosdep_install.log" 2>&1
    rc=$?
    set -e
    cat "$WS/rosdep_install.log"
    ((rc == 0)) || die "rosdep could not resolve every key of package.xml (exit $rc)"
    keys="$(ROS_DISTRO=jazzy rosdep keys --from-paths src --ignore-src | sort)"
    log "rosdep keys of package.xml: $(echo "$keys" | wc -l), all resolved"
fi

log "colcon build"
colcon build --event-handlers console_direct- > "$WS/colcon_build.log" 2>&1 \
    || { cat "$WS/colcon_build.log" >&2; die "colcon build failed"; }
grep -E '^(Starting|Finished|Summary)' "$WS/colcon_build.log" >&2 || true

if [[ "${NT_SKIP_COLCON_TEST:-0}" != "1" ]]; then
    set +u
    # shellcheck disable=SC1091
    COLCON_CURRENT_PREFIX="$WS/install" . "$WS/install/setup.sh"
    set -u
    pytest_args=()
    if [[ -n "${NT_COLCON_PYTEST_ARGS:-}" ]]; then
        read -r -a pytest_args <<< "$NT_COLCON_PYTEST_ARGS"
        pytest_args=(--pytest-args "${pytest_args[@]}")
    fi
    log "colcon test ${pytest_args[*]}"
    set +e
    colcon test --event-handlers console_direct+ "${pytest_args[@]}"
    set -e
    log "colcon test-result --verbose"
    colcon test-result --verbose
fi
log "done: $WS"
