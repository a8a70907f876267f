# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The controller node, plus a way to hang it for a test.

On SIGUSR1 its main thread sleeps inside the executor loop, so no callback or timer runs while
the process and its DDS threads stay alive (a stuck callback, which AUTOMATIC liveliness would
not reveal).
"""

import os
import signal
import sys
import time


sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from nt_event_control.nodes.controller_node import main  # noqa: E402


signal.signal(signal.SIGUSR1, lambda *_: time.sleep(3600))
sys.exit(main())
