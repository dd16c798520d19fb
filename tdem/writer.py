"""Run files written in order on one background thread, off the event loop's path.

A snapshot writes its VTU files (meshio's XML, zlib-compressed: most of a snapshot's time), its
npz, reactions.csv and the .pvd, and the checkpoint after it curve.csv, checkpoint.npz and the
marker. ``OrderedWriter`` takes those writes as jobs and does them one after the other, in the
order they were given, on its own thread, while the event loop goes on: zlib, the file system's
fsync and rename release the GIL, so on a second core the loop hardly waits for them.

What is on disk at any moment is what the same writes done in the loop itself would have left
at some earlier moment: the jobs run in order, each file is written atomically, and after a
failed job none of the later ones runs (its exception is raised in the caller's thread at the
next ``submit`` or ``flush``). So a run killed at any point leaves a checkpoint only with the
snapshot files before it, and ``--resume`` works as before (the run's loop waits for a
checkpoint's files half way to the next snapshot: tdem.run). Every job's arguments must be the
caller's own copies (arrays the loop changes later are copied before they are given).
"""
from __future__ import annotations

import os
import threading
from collections import deque

THREADED: bool | None = None    # the default of OrderedWriter(threaded=): None, a thread where
                                # the process may use more than one core; False: every write inline

def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class OrderedWriter:
    """Jobs ``fn(*args)`` run in order on one thread (inline where the process has one core).

    ``limit``: at most this many jobs queued or running; ``submit`` waits for room (a slow disk
    then holds the loop back instead of piling snapshots up in memory)."""

    def __init__(self, limit: int = 16, threaded: bool | None = None):
        threaded = THREADED if threaded is None else threaded
        self.threaded = _cores() > 1 if threaded is None else threaded
        self.limit = limit
        self._jobs: deque = deque()
        self._busy = False                  # a job is running
        self._error: BaseException | None = None
        self._closed = False
        self._cond = threading.Condition()
        self._thread = None
        if self.threaded:
            self._thread = threading.Thread(target=self._work, name="tdem-writer", daemon=True)
            self._thread.start()

    def submit(self, fn, *args, **kwargs) -> None:
        """Queue ``fn(*args, **kwargs)`` after every job given before it. Raises the exception of
        a job that failed since the last call (then nothing more is written)."""
        if not self.threaded:
            fn(*args, **kwargs)
            return
        with self._cond:
            self._raise()
            if self._closed:
                raise RuntimeError("the writer is closed")
            while len(self._jobs) + self._busy >= self.limit and self._error is None:
                self._cond.wait()
            self._raise()
            self._jobs.append((fn, args, kwargs))
            self._cond.notify_all()

    def flush(self) -> None:
        """Wait until every job given so far is done; raise the exception of one that failed."""
        if not self.threaded:
            return
        with self._cond:
            while (self._jobs or self._busy) and self._error is None:
                self._cond.wait()
            self._raise()

    def close(self) -> None:
        """Finish the jobs given so far (none after a failed one) and stop the thread; raises
        nothing (``flush`` first to see a job's exception)."""
        if not self.threaded or self._closed:
            self._closed = True
            return
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join()

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def _work(self) -> None:
        while True:
            with self._cond:
                while not self._jobs and not self._closed:
                    self._cond.wait()
                if not self._jobs or self._error is not None:
                    self._jobs.clear()
                    self._cond.notify_all()
                    if self._closed:
                        return
                    continue
                fn, args, kwargs = self._jobs.popleft()
                self._busy = True
            try:
                fn(*args, **kwargs)
            except BaseException as exc:    # kept for the caller's thread; later jobs are dropped
                with self._cond:
                    self._error = exc
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()
