# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""The one exception type the core raises for bad configuration."""


class ParameterError(ValueError):
    """A parameter broke a rule.  ``str(err)`` is one line naming it and the rule."""

    def __init__(self, name: str, rule: str):
        self.name = name
        self.rule = rule
        super().__init__(f"parameter '{name}': {rule}")
