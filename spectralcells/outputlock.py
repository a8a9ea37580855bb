"""One writer per output: a lock taken before any file of a run is created, truncated
or replaced.

Two runs on one output would interleave their frames (netCDF4/HDF5 refuses the second
opener with a misleading "Permission denied", while the first writes on) and a second
run with ``--force`` would delete the first one's file under it. So ``run`` (and each
sweep point, and the whole sweep directory) holds :class:`OutputLock` on
``out/NAME.nc`` while it writes ``NAME.nc``, its checkpoint and its PNG.

The lock is an OS lock (``flock`` through the ``filelock`` package) on
``out/NAME.nc.lock``: the kernel drops it when the holder dies, even by SIGKILL, so a
lock can never be stale. The holder's pid goes to the sidecar ``out/NAME.nc.lock.pid``
(written after the lock is held, so it is only ever the holder's) for the message of
whoever finds the output busy; a pid left there by a process that died is reported
as such (:attr:`OutputLock.stale_pid`) and replaced. Both files are removed when the
lock is released (filelock drops a lock whose file was unlinked under it and takes
the new one, so removing them cannot let two writers in).
"""
from __future__ import annotations

import os
from pathlib import Path

from .scene import SceneError


class OutputBusy(SceneError):
    """The output is being written by another process (exit status 2)."""

    def __init__(self, out: Path, pid: int | None):
        who = f"pid {pid}" if pid else "pid unknown"
        super().__init__(f"{str(out)} is being written by another run ({who})")
        self.out, self.pid = out, pid

    def __reduce__(self):   # raised in a Dask worker, it travels back pickled
        return (OutputBusy, (self.out, self.pid))


def lock_path(out) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".lock")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:      # exists, owned by someone else
        return True
    return True


def _read_pid(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


class OutputLock:
    """Exclusive lock on the output ``out`` (a context manager).

    :meth:`acquire` raises :class:`OutputBusy` at once (it never waits) when another
    process holds it. Folders that had to be created for the lock file are removed
    again on :meth:`release` if nothing else was written into them, so a run refused
    after locking leaves no trace."""

    def __init__(self, out):
        self.out = Path(out)
        self.path = lock_path(self.out)
        self.pid_path = self.path.with_name(self.path.name + ".pid")
        self.stale_pid: int | None = None
        self._lock = None
        self._made: list[Path] = []

    def acquire(self) -> "OutputLock":
        from filelock import FileLock, Timeout

        folder = self.path.parent
        missing = []
        while not folder.exists() and folder != folder.parent:
            missing.append(folder)
            folder = folder.parent
        for d in reversed(missing):
            d.mkdir(exist_ok=True)
            self._made.append(d)
        lock = FileLock(str(self.path), timeout=0, thread_local=False)
        try:
            lock.acquire()
        except Timeout:
            self._remove_made()
            raise OutputBusy(self.out, _read_pid(self.pid_path)) from None
        self._lock = lock
        old = _read_pid(self.pid_path)
        if old is not None and old != os.getpid() and not _alive(old):
            self.stale_pid = old
        tmp = self.pid_path.with_name(f".{self.pid_path.name}.{os.getpid()}")
        tmp.write_text(f"{os.getpid()}\n")
        os.replace(tmp, self.pid_path)
        return self

    def release(self) -> None:
        if self._lock is None:
            return
        for p in (self.pid_path, self.path):   # while still held: see the module doc
            try:
                p.unlink()
            except FileNotFoundError:
                pass
        self._lock.release()
        self._lock = None
        self._remove_made()

    def _remove_made(self) -> None:
        for d in reversed(self._made):   # innermost first
            try:
                d.rmdir()
            except OSError:              # something was written there: keep it
                break
        self._made = []

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
