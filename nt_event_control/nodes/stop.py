# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""SIGINT / SIGTERM as a request to stop (nothing heavy imported: :mod:`.entry` uses it first)."""

import signal

# the request an entry point installed before the node's module was imported (None: none)
early = None


class StopRequest:
    """
    SIGINT / SIGTERM as a flag: the handler records the signal and returns.

    ``signals`` lists every signal received, in order (the runner logs how many arrived).
    """

    def __init__(self):
        self.signals = []

    def __call__(self, signum, frame) -> None:
        self.signals.append(signum)

    @property
    def requested(self) -> bool:
        return bool(self.signals)

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self)


def take_early():
    """Return the request an entry point installed (once; None if none)."""
    global early
    request, early = early, None
    return request
