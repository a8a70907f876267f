# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""nt_event_control: event-based control with ROS 2 nodes around a ROS-free numerical core."""
