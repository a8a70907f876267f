# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""rclpy node entry points (plant, observer, controller, simulation driver)."""
