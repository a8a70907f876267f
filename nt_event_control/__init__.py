# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""nt_event_control: event-based control with ROS 2 nodes around a ROS-free numerical core."""

import os as _os

# One BLAS thread unless the user set otherwise (before numpy is imported).  The matrices here
# have a few rows, and OpenBLAS's thread pool only adds waits: a process at real-time priority
# (the bridge's serial thread, the nodes with realtime_priority, the simulated board) spun
# forever in exec_blas_async_wait inside scipy.linalg.expm, with the helper thread it waited for
# unable to run beside two real-time spinners on two cores.
for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    _os.environ.setdefault(_name, '1')
del _name
