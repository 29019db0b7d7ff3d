"""The bench's worker processes: one BLAS thread each unless the user said otherwise, and a
malloc that keeps a freed trial log's memory for the next run."""

import os
import resource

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


def _faults_of_two_logs(_item):
    import numpy as np

    faults = []
    for _ in range(2):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        log = np.ones(2_000_000)  # 16 MB, written through: a trial log's channel
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
        del log
    return faults, os.environ.get("GLIBC_TUNABLES")


def test_a_worker_reuses_a_freed_log_instead_of_faulting_it_in_again(monkeypatch):
    monkeypatch.delenv("GLIBC_TUNABLES", raising=False)
    got = []
    pool.run_all(_faults_of_two_logs, [0], 1, None, got.append, lambda item, why: got.append(why))
    (first, second), tunables = got[0]
    assert tunables == pool.WORKER_ENV["GLIBC_TUNABLES"]
    # The first log is faulted in; the second, the same size, reuses its memory. (Without the
    # tunable glibc maps the second afresh too: 841 then 317 faults here, 2026-12-24.)
    assert first > 50 and second <= first // 10, got
