"""The bench's worker processes: one BLAS thread each unless the user said otherwise."""

import os

from exorehab.bench import pool


def _threads(_item):
    import numpy as np

    a = np.ones((400, 400))
    assert (a @ a)[0, 0] == 400.0  # a product large enough for OpenBLAS to use its threads
    return os.environ.get("OPENBLAS_NUM_THREADS"), len(os.listdir("/proc/self/task"))


def test_workers_run_numpy_with_one_blas_thread_and_leave_the_parent_alone(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    got = []
    pool.run_all(_threads, [0, 1], 2, None, got.append, lambda item, why: got.append(why))
    assert [g[0] for g in got] == ["1", "1"]
    # The worker's main thread and its parent watch only: OpenBLAS started no threads of its own.
    assert [g[1] for g in got] == [2, 2], got
    assert "OPENBLAS_NUM_THREADS" not in os.environ


def test_a_users_thread_count_is_kept(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    got = []
    pool.run_all(_threads, [0], 1, None, got.append, lambda item, why: got.append(why))
    assert got[0][0] == "2"
