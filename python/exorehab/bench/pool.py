"""Worker processes that survive their runs: each worker does one run at a
time, so a worker that dies (a segfault, the OOM killer, ``os._exit`` in a
user's controller) or a run that outlasts its timeout is known by its run,
recorded as that run's failure, and the worker is replaced; the bench goes
on. Workers die with the bench: on Linux the kernel kills them when it dies
(``PR_SET_PDEATHSIG``), elsewhere (and as a second guard) each watches its
parent's pid.

Workers are started with ``spawn`` (a fresh interpreter, never a fork of a
process that may hold other threads' locks), so a script that calls
``bench.run`` needs the usual ``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from multiprocessing.connection import wait

_PR_SET_PDEATHSIG = 1
#: How often (s) a worker checks that its parent is still alive.
PARENT_CHECK_S = 0.5


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass

    def watch():
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(PARENT_CHECK_S)

    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


def _worker(conn, parent: int, fn: Callable) -> None:
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the bench's to handle
    while True:
        try:
            item = conn.recv()
        except (EOFError, OSError):
            return
        if item is None:
            return
        conn.send(("started", None))
        conn.send(("result", fn(item)))


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "worker died"
    if code < 0:
        try:
            return f"worker died (exit code {code}, {signal.Signals(-code).name})"
        except ValueError:
            return f"worker died (exit code {code})"
    return f"worker died (exit code {code})"


#: Environment of a worker (a value the user set is kept):
#:
#: - one BLAS/OpenMP thread each. A worker is one run at a time on one core;
#:   OpenBLAS's own threads only spun against the other workers (2 % of the
#:   quick suite's time, issue 19).
#: - glibc's malloc keeps freed blocks up to 32 MB in its heap instead of
#:   returning them to the kernel (``mmap_threshold``, its largest value,
#:   and ``trim_threshold``). A trial's log is one block per channel, up to
#:   a few MB each, so otherwise every run mapped its log afresh and took a
#:   page fault per 4 KB of it: 6–7 % of the suite's time (every 10th run of
#:   the default suite, 11.6–12.5 s against 10.9–11.7 s, three runs each,
#:   2026-12-24). A worker's memory stays at its peak between runs; the
#:   arithmetic is untouched. Ignored by other C libraries.
WORKER_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "GLIBC_TUNABLES": "glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=1073741824",
}


class _Slot:
    def __init__(self, ctx, fn):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker, args=(child, os.getpid(), fn), daemon=True, name="exorehab-bench")
        # A spawned interpreter takes the environment at its start (numpy reads it on import).
        added = {k: v for k, v in WORKER_ENV.items() if k not in os.environ}
        os.environ.update(added)
        try:
            self.proc.start()
        finally:
            for k in added:
                os.environ.pop(k, None)
        child.close()
        self.item = None
        self.started: float | None = None

    def give(self, item) -> None:
        self.item, self.started = item, None
        self.conn.send(item)

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self.conn.close()

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.proc.join(timeout=5)
        self.kill()


def run_all(
    fn: Callable,
    items: Iterable,
    workers: int,
    timeout: float | None,
    on_result: Callable,
    on_failure: Callable,
) -> None:
    """``fn(item)`` for every item in ``workers`` processes; ``on_result(result)``
    as each finishes, ``on_failure(item, reason)`` for an item whose worker
    died or that ran longer than ``timeout`` seconds (None: no limit)."""
    ctx = multiprocessing.get_context("spawn")
    pending = deque(items)
    slots: list[_Slot] = []
    try:

        def fill() -> None:
            idle = [s for s in slots if s.item is None]
            while pending and (idle or len(slots) < workers):
                reused = bool(idle)
                slot = idle.pop() if idle else _Slot(ctx, fn)
                if not reused:
                    slots.append(slot)
                try:
                    slot.give(pending[0])
                except OSError:  # the worker died before taking the run: replaced
                    slot.item = None
                    slot.kill()
                    slots.remove(slot)
                    if not reused:  # a new worker that cannot start: the run's failure, not a loop
                        on_failure(pending.popleft(), _describe_exit(slot.proc.exitcode))
                    continue
                pending.popleft()

        while pending or any(s.item is not None for s in slots):
            fill()
            busy = [s for s in slots if s.item is not None]
            now = time.monotonic()
            deadlines = [s.started + timeout - now for s in busy if timeout is not None and s.started is not None]
            wait(
                [s.conn for s in busy] + [s.proc.sentinel for s in busy],
                timeout=max(0.0, min(deadlines)) if deadlines else None,
            )
            finished = []
            for s in busy:
                died = False
                try:
                    while s.item is not None and s.conn.poll():
                        kind, value = s.conn.recv()
                        if kind == "started":
                            s.started = time.monotonic()
                        else:
                            s.item = None
                            finished.append(value)
                except (EOFError, OSError):
                    died = True
                if s.item is None:
                    continue
                if died or not s.proc.is_alive():
                    item, s.item = s.item, None
                    s.kill()
                    slots.remove(s)
                    on_failure(item, _describe_exit(s.proc.exitcode))
                elif timeout is not None and s.started is not None and time.monotonic() - s.started > timeout:
                    item, s.item = s.item, None
                    s.kill()
                    slots.remove(s)
                    on_failure(item, f"timeout after {timeout:g} s (the worker was killed)")
            # The idle workers get their next runs before the finished ones are recorded (a
            # transaction each): a worker never waits for the store.
            fill()
            for value in finished:
                on_result(value)
    finally:
        for s in slots:
            if s.item is not None:
                s.kill()
            else:
                s.stop()
