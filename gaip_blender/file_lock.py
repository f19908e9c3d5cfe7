"""An advisory lock beside a file, so that writers of one .blend take turns (bake command, batch-bake
operator, any number of processes).

The lock is an OS lock on `<file>.lock` (flock on POSIX, msvcrt.locking on Windows): the OS releases it
when the holder exits, even when killed, so a crashed writer never leaves a stale lock behind. The lock
file itself stays; it only ever holds the last holder's pid and time, for messages.
"""
import errno
import os
import time
from contextlib import contextmanager
from pathlib import Path

from .errors import GaipError

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None
    import msvcrt


class LockTimeout(GaipError):
    """Another writer held the lock for longer than the timeout."""


def lock_path(target):
    target = Path(target)
    return target.with_name(target.name + ".lock")


def _try_lock(fd):
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:
            os.lseek(fd, 0, os.SEEK_SET)
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        return True
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK, errno.EDEADLK):
            return False
        raise


def _unlock(fd):
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_UN)
    else:
        os.lseek(fd, 0, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)


def _holder(path):
    try:
        return path.read_text(encoding="utf-8", errors="replace").strip() or "another process"
    except OSError:
        return "another process"


@contextmanager
def file_lock(target, timeout=120.0, poll=0.05):
    """Hold the lock of `target` (a path) inside the with block. LockTimeout names the lock file and its
    last holder when it cannot be had within `timeout` seconds."""
    path = lock_path(target)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise GaipError(f"{path}: cannot create the lock file ({exc.strerror or exc})") from None
    try:
        deadline = time.monotonic() + timeout
        while not _try_lock(fd):
            if time.monotonic() >= deadline:
                raise LockTimeout(f"{target}: another writer ({_holder(path)}) held {path.name} for more than "
                                  f"{timeout:g} s")
            time.sleep(poll)
        try:
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, f"pid {os.getpid()} since {time.strftime('%H:%M:%S')}".encode())
        except OSError:
            pass  # the note is only for messages
        try:
            yield path
        finally:
            _unlock(fd)
    finally:
        os.close(fd)


def file_stamp(path):
    """What changes whenever a file is replaced or rewritten (None: no such file)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return (st.st_mtime_ns, st.st_size, getattr(st, "st_ino", 0))
