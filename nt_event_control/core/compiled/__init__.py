# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The compiler beside the mathematics: numba compiles the core's per-sample functions.

Nothing of the mathematics (the classes of :mod:`nt_event_control.core`) imports this package;
:mod:`..build` attaches compiled steps to what it builds (:mod:`.attach`), and the offline
simulator and the sweep run whole loops through it (:mod:`.compiled_run`, :mod:`.lanes`).
"""
