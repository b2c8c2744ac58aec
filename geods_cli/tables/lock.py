"""An exclusive lock on a file, held by one process at a time: ``fcntl.flock`` (POSIX systems).

The lock belongs to the open file, not to the file's existence: the kernel drops it when the
holder closes the file or dies, SIGKILL included, so a crashed process never leaves a job locked
and there is no stale lock file to clean up. Two opens of the file conflict even within one
process. On a network file system the lock holds across machines where the file system supports
``flock`` (Linux NFS clients map it onto NFS byte-range locks).
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

__all__ = ["Lock"]


class Lock:
    """An exclusive lock on ``path`` (the file is created when missing and never removed).

    ``acquire()`` tries once (True: this object holds the lock; False: another holder has it),
    ``acquire(wait=True)`` blocks until it is free; ``release()`` drops it. As a context manager
    the lock is released on exit::

        with Lock(folder / "lock") as lock:
            if lock.held:
                ...
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self, wait: bool = False) -> bool:
        if self._fd is not None:
            return True
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return True

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)  # closing the only descriptor of this open file drops its flock

    def __enter__(self) -> "Lock":
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
