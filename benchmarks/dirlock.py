"""An exclusive lock on a run directory for the whole life of the run that writes it.

Two runs writing one directory would interleave their episodes in one ``episodes.jsonl``; the
second run to start is refused instead, naming the process that holds the directory. The lock
is an advisory ``flock`` on ``DIR/.lock``: the kernel releases it when the holder exits, however
it exits, so a crashed run never leaves a directory locked.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

LOCK_NAME = ".lock"


class DirectoryInUse(RuntimeError):
    """Another live process holds the run directory."""


class DirectoryLock:
    """``with DirectoryLock(path):`` holds ``path`` (created if missing) exclusively."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self._fd: int | None = None

    def acquire(self) -> DirectoryLock:
        self.directory.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.directory / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise DirectoryInUse(f"{self.directory} is in use by another run (process "
                                 f"{holder}); wait for it to finish or choose another "
                                 "directory") from None
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError:  # e.g. a full disk: the caller says so, and holds nothing
            os.close(fd)
            raise
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DirectoryLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
