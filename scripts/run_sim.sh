#!/usr/bin/env bash
# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
# The main job: set up (idempotent) and run the paper's Sec. 6 PMSM scenario through the
# three ROS nodes in one process (lockstep), print a summary and write plots to out/sim/.
#   scripts/run_sim.sh [extra sim arguments, e.g. --duration 2, --record out/run1 (a rosbag2 + MCAP
#   recording of the run) or --ros-args -p controller:m:=0.4]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
"$ROOT/scripts/setup_env.sh"
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec "$ROOT/.venv/bin/python" -m nt_event_control.nodes.sim_main --params-file config/pmsm.yaml --out out/sim "$@"
