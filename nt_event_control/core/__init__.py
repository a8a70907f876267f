# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
ROS-free numerical core of Dong & Zhao (2024), *Mathematics* 12, 1716.

Everything here is plain Python/numpy/scipy/sympy so that it can be tested,
benchmarked and swept offline; the ROS nodes in :mod:`nt_event_control.nodes`
are thin wrappers around these classes.
"""
