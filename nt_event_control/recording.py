# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Recordings: rosbag2 storage folders with MCAP storage, written by ``rosbags`` (no ROS needed).

A recording ``BAG/`` holds ``metadata.yaml`` (rosbag2 format version 9) and ``BAG.mcap`` (profile
``ros2``, schemas ``ros2msg``, messages ``cdr``): ``ros2 bag info``, ``ros2 bag play``, Foxglove
and PlotJuggler open it, and ``mcap-ros2-support`` reads it.  Messages are written as the
serialized bytes they arrived with, never re-encoded.

Shared by the ``recorder`` node and the main job's ``--record`` option (``nodes/recorder.py``).
Memory: the open MCAP chunk (about 1 MiB of messages, zstd-compressed when it is closed) and its
index are the only per-message state; each closed chunk leaves one index entry (about 100 bytes
per MiB written) until the bag is closed.
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path


COMPRESSIONS = ('zstd', 'none')


class RecordingError(RuntimeError):
    """A recording cannot be made or finished; the message is one line naming the path."""


def default_bag_path(now: datetime.datetime | None = None) -> str:
    """Return ``ros2 bag record``'s default folder name, ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return (now or datetime.datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def check_new_bag_path(path) -> Path:
    """
    Return ``path`` if a new recording can be created there; raise RecordingError otherwise.

    A recording is never overwritten or appended to, so the folder must not exist.  Missing
    parent folders are created then, so the nearest existing one must be a writable folder.
    """
    if not str(path).strip():
        raise RecordingError('recording path is empty: give the folder to create')
    p = Path(path)
    if p.exists() or p.is_symlink():
        raise RecordingError(
            f"recording path '{p}' exists already: give a new folder (a recording is never "
            f'overwritten or appended to)'
        )
    parent = p.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise RecordingError(f"recording path '{p}': '{parent}' is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RecordingError(f"recording path '{p}': cannot create it, '{parent}' is not writable")
    return p


_typestore = None


def typestore():
    """Return rosbags' Jazzy type store: message definitions and RIHS01 hashes, loaded once."""
    global _typestore
    if _typestore is None:
        from rosbags.typesys import get_typestore
        from rosbags.typesys import Stores

        _typestore = get_typestore(Stores.ROS2_JAZZY)
    return _typestore


def type_hash(msgtype: str) -> str | None:
    """Return the RIHS01 type hash of ``pkg/msg/Type`` in the Jazzy typestore, None if unknown."""
    store = typestore()
    if msgtype not in store.types:
        return None
    return store.hash_rihs01(msgtype)


class BagWriter:
    """
    One recording being written: ``create()``, ``add_topic()``, ``write()``..., ``close()``.

    ``close()`` is idempotent and leaves a complete bag (index, summary, metadata.yaml) whatever
    happened before; a bag that could not be opened leaves nothing behind.
    """

    def __init__(self, path, compression: str = 'zstd'):
        if compression not in COMPRESSIONS:
            raise RecordingError(
                f"recording compression must be one of {', '.join(COMPRESSIONS)}, "
                f'got {compression!r}'
            )
        self.path = check_new_bag_path(path)
        self.compression = compression
        self._writer = None
        self._topics = {}  # topic name -> rosbags Connection
        self.closed = False

    def create(self) -> BagWriter:
        """Create the folder and the MCAP file; on failure remove what was created."""
        from rosbags.rosbag2 import CompressionFormat
        from rosbags.rosbag2 import CompressionMode
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer

        self.path = check_new_bag_path(self.path)
        created = [self.path]
        parent = self.path.absolute().parent
        while not parent.exists():
            created.append(parent)
            parent = parent.parent
        writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if self.compression == 'zstd':
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            writer.open()
        except Exception as err:
            _remove_created(created)
            raise RecordingError(
                f"recording path '{self.path}': cannot create it ({err})"
            ) from None
        self._writer = writer
        return self

    def add_topic(self, topic: str, msgtype: str, offered_qos=()):
        """
        Register a topic of type ``pkg/msg/Type``; return the handle for :meth:`write`.

        ``offered_qos`` is a list of ``rosbags.interfaces.Qos`` (what its publishers offer, for
        ``ros2 bag play``).
        """
        if type_hash(msgtype) is None:
            raise RecordingError(
                f"topic '{topic}': message type '{msgtype}' is not in the Jazzy typestore; it "
                f'cannot be recorded with its definition'
            )
        if topic in self._topics:
            raise RecordingError(f"topic '{topic}' is recorded already")
        handle = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=list(offered_qos)
        )
        self._topics[topic] = handle
        return handle

    def write(self, handle, log_time_ns: int, data) -> None:
        """Append one serialized message received at ``log_time_ns`` (ns since the epoch)."""
        self._writer.write(handle, log_time_ns, data)

    def message_counts(self) -> dict:
        """Return {topic: messages written}, in the order the topics were added."""
        if self._writer is None:
            return dict.fromkeys(self._topics, 0)
        counts = self._writer.counts
        return {topic: counts[h.id] for topic, h in self._topics.items()}

    def size_bytes(self) -> int:
        """Return the bytes on disk so far (the open chunk is not yet among them)."""
        try:
            return sum(f.stat().st_size for f in self.path.iterdir() if f.is_file())
        except OSError:
            return 0

    def close(self) -> dict:
        """Finish the bag (chunk, index, summary, metadata.yaml); return its summary."""
        if not self.closed and self._writer is not None:
            self.closed = True
            try:
                self._writer.close()
            except Exception as err:
                raise RecordingError(
                    f"recording '{self.path}': could not be finished ({err})"
                ) from None
        self.closed = True
        counts = self.message_counts()
        return {
            'path': str(self.path),
            'messages': sum(counts.values()),
            'messages_per_topic': counts,
            'size_mb': self.size_bytes() / 1e6,
        }


def _remove_created(paths) -> None:
    """Remove the given folders (innermost first) and the files the writer put into them."""
    for p in paths:
        try:
            if p.is_dir():
                for f in p.iterdir():
                    if f.is_file():
                        f.unlink()
                p.rmdir()
        except OSError:
            pass
