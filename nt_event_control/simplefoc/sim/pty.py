# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The simulated board's serial transport: a pseudo-terminal published at a symlink.

A client opens the pty's slave through the symlink with pyserial exactly as it would open
``/dev/ttyACM0``.  :meth:`PtyPort.plug` publishes a fresh pty (a new session), :meth:`unplug`
removes the link and closes the pty, so a client's open port hangs up (EOF/EIO) as it would when
the cable is pulled.

Opens of the slave are seen (inotify, :meth:`PtyPort.new_opens`): that is how the board models
an auto-reset on DTR, which Linux asserts whenever a serial port is opened.  Not a serial line:
no baud rate, no USB frames, no modem lines (pyserial's DTR/RTS calls fail quietly on a pty).
Output that finds the pty buffer full (nobody reading) or the port unplugged is dropped and
counted (``tx_dropped_lines``); lines written while no client has the port open stay in the pty's
buffer until it is full (a client should ``reset_input_buffer()`` after opening, as it would with
a real board).
"""

from __future__ import annotations

import ctypes
import os
import struct
import tty

from ...core.errors import ParameterError


_IN_OPEN = 0x20
_EVENT = struct.Struct('iIII')


class _OpenWatch:
    """Count open() calls on one file (Linux inotify, through libc)."""

    def __init__(self, path: str):
        self.fd = None
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            fd = libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
            if fd >= 0 and libc.inotify_add_watch(fd, os.fsencode(path), _IN_OPEN) >= 0:
                self.fd = fd
            elif fd >= 0:
                os.close(fd)
        except (OSError, AttributeError):  # no inotify: opens are not seen
            self.fd = None

    def count(self) -> int:
        n = 0
        while self.fd is not None:
            try:
                data = os.read(self.fd, 4096)
            except (BlockingIOError, InterruptedError):
                break
            i = 0
            while i + _EVENT.size <= len(data):
                _, mask, _, length = _EVENT.unpack_from(data, i)
                n += bool(mask & _IN_OPEN)
                i += _EVENT.size + length
        return n

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


class PtyPort:
    """One end of the serial cable: the board's side of a pty."""

    def __init__(self, link: str):
        self.link = os.path.abspath(link)
        self.session = 0
        self.slave_path = None
        self._master = None
        self._slave = None
        self._pending = b''  # the unwritten rest of a line (pty buffer full)
        self._watch = None
        self.opens = 0  # times a client opened the port (all sessions)
        self.tx_bytes = 0
        self.rx_bytes = 0
        self.tx_dropped_lines = 0

    @property
    def plugged(self) -> bool:
        return self._master is not None

    @property
    def fd(self):
        """Return the master's file descriptor to wait on, or None while unplugged."""
        return self._master

    def plug(self) -> str:
        """Publish a fresh pty at ``link``; a new session.  Returns the slave path."""
        if self._master is not None:
            return self.slave_path
        master, slave = os.openpty()
        try:
            tty.setraw(slave)
            os.set_blocking(master, False)
            path = os.ttyname(slave)
            tmp = f'{self.link}.{os.getpid()}.{self.session + 1}.tmp'
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(path, tmp)
            os.replace(tmp, self.link)
        except OSError as exc:
            os.close(master)
            os.close(slave)
            raise ParameterError(
                'link', f'cannot publish the pty at {self.link}: {exc.strerror}'
            ) from None
        self._master, self._slave, self.slave_path = master, slave, path
        self._pending = b''
        self._watch = _OpenWatch(path)
        self.session += 1
        return path

    def new_opens(self) -> int:
        """Return how many times a client opened the port since the last call."""
        n = self._watch.count() if self._watch is not None else 0
        self.opens += n
        return n

    def unplug(self) -> bool:
        """Remove the link and close the pty; False if it was not plugged."""
        if self._master is None:
            return False
        try:
            os.unlink(self.link)
        except FileNotFoundError:
            pass
        os.close(self._master)
        os.close(self._slave)
        self._master = self._slave = None
        self._pending = b''
        if self._watch is not None:
            self._watch.close()
            self._watch = None
        return True

    def emit(self, data: bytes) -> bool:
        """Write one line without blocking; False (and counted) if it had to be dropped."""
        fd = self._master
        if fd is not None and self._pending:  # finish a partly written line first
            try:
                n = os.write(fd, self._pending)
            except OSError:
                n = 0
            self.tx_bytes += n
            self._pending = self._pending[n:]
        if fd is None or self._pending:
            self.tx_dropped_lines += 1
            return False
        try:
            n = os.write(fd, data)
        except OSError:
            self.tx_dropped_lines += 1
            return False
        self.tx_bytes += n
        if n < len(data):
            self._pending = data[n:]
        return True

    def read(self) -> bytes:
        """Return what the client wrote since the last call (b'' if nothing or unplugged)."""
        fd = self._master
        chunks = []
        while fd is not None:
            try:
                data = os.read(fd, 4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if not data:
                break
            self.rx_bytes += len(data)
            chunks.append(data)
        return b''.join(chunks)
