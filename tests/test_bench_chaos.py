"""Chaos: `exorehab bench` killed with SIGKILL at points drawn from a seeded
schedule, and started twice at once into the same --out; then the store is
checked — every run recorded exactly once, nothing lost, no worker left
behind — and the final export is byte-identical to an uninterrupted run's."""

import os
import random
import signal
import sqlite3
import subprocess
import sys
import time

import pytest
from conftest import ROOT, nuaa7_suite

from exorehab.bench import store

CHAOS = (
    nuaa7_suite("chaos", 11, 4, 3.0, "perturbation = 0.05, ")
    + """[[entries.tasks]]
name = "held"
held_out = true
kind = "Sinusoid"
joints = ["shoulder_fe"]
duration_s = 2.5
amplitude_deg = { shoulder_fe = 10.0 }
frequency_hz = 0.9
offset_deg = { shoulder_fe = 40.0, elbow_fe = 90.0 }
[[entries.controllers]]
name = "PID"
[[entries.controllers]]
name = "CTC"
[[entries.controllers]]
python = "user_controller:SlowPD"
[[entries.controllers]]
python = "user_controller:Broken"
"""
)
RUNS = 2 * 4 * 4
EXPORTS = ("results.csv", "failures.csv", "results.parquet", "leaderboard.md")
SCHEDULE_SEED = 20261217
ROUNDS = 12


def _env():
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "python"), str(ROOT / "tests")])}


def _start(suite, out, workers=2):
    cmd = [sys.executable, "-m", "exorehab", "bench", str(suite), "--out", str(out), "--workers", str(workers)]
    return subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _recorded(out) -> int:
    if not (out / store.STORE).exists():
        return 0
    try:
        with sqlite3.connect(f"file:{out / store.STORE}?mode=ro", uri=True, timeout=5) as c:
            return c.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:  # the store not made yet
        return 0


def _workers_of(pid: int) -> set[int]:
    found = set()
    for p in os.listdir("/proc"):
        if not p.isdigit():
            continue
        try:
            with open(f"/proc/{p}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{p}/cmdline") as f:
                spawned = "spawn_main" in f.read()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and spawned:
            found.add(int(p))
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _check_consistent(out) -> None:
    """Every recorded run has all its rows; no row without its run."""
    if not (out / store.STORE).exists():
        return
    with sqlite3.connect(f"file:{out / store.STORE}?mode=ro", uri=True, timeout=5) as c:
        try:
            runs = c.execute("SELECT robot, task, subject, scenario, controller, n_rows FROM runs").fetchall()
        except sqlite3.OperationalError:
            return  # killed before its schema was made
        counts = dict(
            ((r[:5]), r[5])
            for r in c.execute(
                "SELECT robot, task, subject, scenario, controller, COUNT(*) FROM results "
                "GROUP BY robot, task, subject, scenario, controller"
            )
        )
    assert {r[:5]: r[5] for r in runs} == counts, "a run is recorded whole or not at all"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_random_kills_and_concurrent_starts_lose_nothing_and_run_nothing_twice(tmp_path):
    suite = tmp_path / "chaos.toml"
    suite.write_text(CHAOS)
    clean = tmp_path / "clean"
    done = _start(suite, clean)
    assert done.wait(timeout=300) == 0, done.stderr.read()
    out = tmp_path / "chaos"
    rng = random.Random(SCHEDULE_SEED)
    kills, midway, late, refused, orphans = 0, 0, 0, 0, 0

    # A second bench while one writes there is refused, in one line. The
    # first is stopped meanwhile (a stalled writer still holds its lock), so
    # that its kill below lands mid-way whatever the machine's speed.
    first = _start(suite, out, workers=1)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and _recorded(out) == 0:
        time.sleep(0.02)
    first.send_signal(signal.SIGSTOP)
    second = _start(suite, out)
    assert second.wait(timeout=120) == 2
    (line,) = second.stderr.read().strip().splitlines()
    assert f"{out}: another exorehab bench (pid {first.pid}) is writing there" in line
    refused += 1
    for round_ in range(ROUNDS):
        # Each round: a bench with 1 or 2 workers, sometimes a second one a
        # little later, all killed once the store holds a drawn number of
        # runs more, or after a drawn delay (in the start-up, the runs or the export).
        if round_ == 0:
            procs, more, delay = [first], 0, 0.0
        else:
            procs = [_start(suite, out, rng.choice((1, 2)))]
            if rng.random() < 0.4:
                time.sleep(rng.uniform(0.0, 1.5))
                procs.append(_start(suite, out, rng.choice((1, 2))))
            # Killed after a few runs more, or after a delay (which may outlast the whole suite on a fast
            # machine): the delays wait until three kills have landed mid-way, so the schedule tests what
            # it claims to whatever the machine's speed (a CI run had only 2 of 12 mid-way).
            by_count = rng.random() < 0.6 or midway < 3
            more, delay = (rng.randint(1, 6), 60.0) if by_count else (RUNS, rng.uniform(0.3, 4.0))
        target = min(RUNS, _recorded(out) + more)
        end = time.monotonic() + delay
        workers: set[int] = set()
        while time.monotonic() < end and _recorded(out) < target and any(p.poll() is None for p in procs):
            for p in procs:
                workers |= _workers_of(p.pid)
            time.sleep(0.02)
        at_kill = _recorded(out)
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
                kills += 1
                midway += 0 < at_kill < RUNS
                late += at_kill == RUNS  # in the start-up or the export of a complete store
        for p in procs:
            code = p.wait(timeout=60)
            err = p.stderr.read()
            assert code in (0, 2, -signal.SIGKILL), err
            if code == 2:
                assert "another exorehab bench" in err and len(err.strip().splitlines()) == 1
                refused += 1
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.05)
        orphans += sum(map(_alive, workers))
        _check_consistent(out)
        print(f"round {round_}: {len(procs)} started, {at_kill} of {RUNS} runs in the store at the kill")

    final = _start(suite, out)
    assert final.wait(timeout=300) == 0, final.stderr.read()
    with sqlite3.connect(out / store.STORE) as c:
        attempts = c.execute("SELECT COUNT(*), MIN(attempts), MAX(attempts) FROM runs").fetchone()
        statuses = dict(c.execute("SELECT status, COUNT(*) FROM runs GROUP BY status").fetchall())
    print(
        f"chaos: {kills} kills ({midway} mid-way through the runs, {late} once all were in), "
        f"{refused} concurrent starts refused"
    )
    assert attempts == (RUNS, 1, 1), "every run recorded exactly once, none run twice"
    assert statuses == {"done": 24, "failed": 8}
    assert orphans == 0, "no worker outlives its bench"
    assert kills >= ROUNDS and midway >= 3 and refused >= 1
    for name in EXPORTS:
        assert (out / name).read_bytes() == (clean / name).read_bytes(), name
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
