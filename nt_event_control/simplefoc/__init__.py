# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""SimpleFOC hardware bridge: Commander protocol, serial link, simulated device (no ROS)."""
