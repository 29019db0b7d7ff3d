"""The bench's results store: transactions, resume checks, one writer, one
configuration, foreign folders, atomic exports, dying and hanging workers
(the bench reliability issue, items 1-5; each test names its item)."""

import csv
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest
from conftest import ROOT, nuaa7_suite

from exorehab import bench as S
from exorehab.bench import store

SMALL = (
    nuaa7_suite("small", 3, 2, 0.3)
    + """[[entries.controllers]]
name = "PID"
[[entries.controllers]]
name = "CTC"
"""
)


@pytest.fixture
def small(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "tests"))
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return S.load(path)


def read(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def files(out):
    return {name: (out / name).read_bytes() for name in ("results.csv", "failures.csv", "results.parquet")}


def db(out):
    return sqlite3.connect(f"file:{out / store.STORE}?mode=ro", uri=True)


def cli(*args, **kw):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "python"), str(ROOT / "tests")])}
    return subprocess.run(
        [sys.executable, "-m", "exorehab", "bench", *map(str, args)], env=env, capture_output=True, text=True, **kw
    )


def test_a_kill_while_exporting_leaves_whole_files_and_a_run_missing_rows_is_redone(small, tmp_path, monkeypatch):
    """Item 1: results.csv was rewritten in place; a kill in that window left
    335 of 3,024 rows while runs.csv listed every run as done."""
    clean, out = tmp_path / "clean", tmp_path / "out"
    S.run(small, clean, workers=1)
    S.run(small, out, workers=1)
    before = files(out)
    # A kill during the export: the temporary file is written, the rename never happens.
    real = store.write_atomic

    def killed(path, data):
        tmp = path.with_name(f".{path.name}.999999.tmp")  # as a killed bench of another pid leaves it
        tmp.write_bytes((data.encode() if isinstance(data, str) else data)[:100])
        raise KeyboardInterrupt  # the process is interrupted here

    monkeypatch.setattr(store, "write_atomic", killed)
    with pytest.raises(KeyboardInterrupt):
        S.run(small, out, workers=1)
    assert files(out) == before, "the files are the old ones, whole"
    monkeypatch.setattr(store, "write_atomic", real)
    # A run recorded as done whose rows are gone is found at resume, redone and reported.
    with sqlite3.connect(out / store.STORE) as c:
        c.execute("DELETE FROM results WHERE subject = 'P001' AND controller = 'CTC' AND metric != 'failed'")
    res = S.run(small, out, workers=1)
    assert res["repaired"] == 1 and res["ran"] == 1
    assert files(out) == files(clean)
    assert not any(p.name.endswith(".tmp") for p in out.iterdir())
    board = (out / "leaderboard.md").read_text()
    assert board.count("| 0 / 0 / 0 / 2 |") == 2, "the leaderboard counts every run"


def test_an_interrupted_bench_resumes_with_the_missing_runs_only(small, tmp_path):
    S.run(small, tmp_path / "full", workers=1)
    part = tmp_path / "part"
    S.run(small, part, workers=1)
    # Two runs never committed (a kill before their transaction).
    with sqlite3.connect(part / store.STORE) as c:
        for table in ("results", "runs"):
            c.execute(f"DELETE FROM {table} WHERE subject = 'P000'")
    res = S.run(small, part, workers=2)
    assert (res["ran"], res["repaired"]) == (2, 0)
    assert files(part) == files(tmp_path / "full")
    assert S.run(small, part, workers=2)["ran"] == 0


def test_a_second_bench_into_the_same_folder_is_refused(small, tmp_path):
    """Item 2: two benches into one --out both ran, 149 runs twice."""
    out = tmp_path / "out"
    out.mkdir()
    holder = store.Lock(out)  # a bench writing there
    try:
        with pytest.raises(S.BenchError, match=rf"{out}: another exorehab bench \(pid {os.getpid()}\) is writing"):
            S.run(small, out, workers=1)
        done = cli(tmp_path / "small.toml", "--out", out, "--workers", 1)
        assert done.returncode == 2 and done.stdout == ""
        (line,) = done.stderr.strip().splitlines()
        assert line.startswith(f"exorehab: error: {out}: another exorehab bench") and "--out" in line
    finally:
        holder.close()
    assert S.run(small, out, workers=1)["ran"] == 4  # the lock went with its holder
    with db(out) as c:
        assert c.execute("SELECT COUNT(*), SUM(attempts) FROM runs").fetchone() == (4, 4)


def test_a_changed_suite_is_refused_and_fresh_starts_again(small, tmp_path):
    """Item 3: seed = 7 into a seed-0 folder ran nothing and labelled the seed-0 results "Seed 7"."""
    out = tmp_path / "out"
    S.run(small, out, workers=1)
    before = files(out)
    seven = small.model_copy(update={"seed": 7})
    with pytest.raises(S.BenchError, match=rf"{out}: holds the results of another configuration.*seed 3 → 7.*--fresh"):
        S.run(seven, out, workers=1)
    assert files(out) == before
    # --quick has runs of its own (here: two of three patients).
    three = small.model_copy(update={"population": small.population.model_copy(update={"size": 3})})
    S.run(three, tmp_path / "quick", workers=1, quick=True)
    with pytest.raises(S.BenchError, match=r"differs in quick True → False\)"):
        S.run(three, tmp_path / "quick", workers=1)
    (tmp_path / "seven.toml").write_text(SMALL.replace("seed = 3", "seed = 7"))
    done = cli(tmp_path / "seven.toml", "--out", out, "--workers", 1)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "seed 3 → 7" in done.stderr
    res = S.run(seven, out, workers=1, fresh=True)
    assert res["ran"] == 4 and "Seed 7" in (out / "leaderboard.md").read_text()
    S.run(seven, tmp_path / "seven", workers=1)
    assert files(out) == files(tmp_path / "seven")


def test_a_folder_of_someone_elses_files_is_refused_untouched(small, tmp_path):
    """Item 4: a foreign results.csv in --out was overwritten row by row under its own header."""
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "results.csv").write_text("patient,score\nA,1\n")
    refused = rf"{out}: has files this bench did not write \(results.csv\).*another --out"
    with pytest.raises(S.BenchError, match=refused):
        S.run(small, out, workers=1)
    with pytest.raises(S.BenchError, match="did not write"):
        S.run(small, out, workers=1, fresh=True)  # --fresh discards only a store of ours
    assert sorted(p.name for p in out.iterdir()) == ["results.csv"]
    assert (out / "results.csv").read_text() == "patient,score\nA,1\n"
    done = cli(tmp_path / "small.toml", "--out", out)
    assert done.returncode == 2 and "did not write" in done.stderr and len(done.stderr.strip().splitlines()) == 1
    # A store that is not one: refused, not replaced.
    other = tmp_path / "other"
    other.mkdir()
    (other / store.STORE).write_bytes(b"not a database" * 100)
    with pytest.raises(S.BenchError, match="not a bench store"):
        S.run(small, other, workers=1)
    (tmp_path / "file").write_text("x")
    with pytest.raises(S.BenchError, match="not a folder"):
        S.run(small, tmp_path / "file", workers=1)


DYING = (
    SMALL
    + """
[[entries.controllers]]
python = "user_controller:Dies"
[[entries.controllers]]
python = "user_controller:Hangs"
"""
)


def test_a_dying_or_hanging_worker_is_a_failed_run_and_the_bench_goes_on(tmp_path, monkeypatch):
    """Item 5: a worker's death ended the bench with BrokenProcessPool; a hang hung it."""
    monkeypatch.syspath_prepend(str(ROOT / "tests"))
    (tmp_path / "d.toml").write_text(DYING)
    suite = S.load(tmp_path / "d.toml")
    out = tmp_path / "out"
    start = time.monotonic()
    res = S.run(suite, out, workers=2, timeout=5.0)
    assert time.monotonic() - start < 90
    assert (res["runs"], res["ran"], res["failed"]) == (8, 8, 4)
    reasons = {(r[2], r[4]): r[5] for r in read(out / "failures.csv")[1:]}
    assert reasons == {
        ("P000", "Dies"): "worker died (exit code 3)",
        ("P001", "Dies"): "worker died (exit code 3)",
        ("P000", "Hangs"): "timeout after 5 s (the worker was killed)",
        ("P001", "Hangs"): "timeout after 5 s (the worker was killed)",
    }
    board = (out / "leaderboard.md").read_text()
    assert "| Dies | nan | nan | nan | nan | nan | 2 / 0 / 0 / 2 |" in board
    # Failed runs are not retried on resume unless asked; then only they are.
    assert S.run(suite, out, workers=2, timeout=5.0)["ran"] == 0
    res = S.run(suite, out, workers=2, timeout=2.0, retry_failed=True)
    assert (res["ran"], res["retried"], res["failed"]) == (4, 4, 4)
    with db(out) as c:
        attempts = dict(c.execute("SELECT controller || subject, attempts FROM runs").fetchall())
    assert attempts["HangsP000"] == 2 and attempts["PIDP000"] == 1
    assert "timeout after 2 s" in (out / "failures.csv").read_text()


def _children(pid: int) -> set[int]:
    out = set()
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                with open(f"/proc/{p}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.add(int(p))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline") as f:
            return f.read()
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_the_workers_die_with_a_killed_bench(tmp_path):
    """Item 5: kill -9 of the bench left its pool workers computing under PID 1."""
    (tmp_path / "d.toml").write_text(DYING)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "python"), str(ROOT / "tests")])}
    cmd = [sys.executable, "-m", "exorehab", "bench", str(tmp_path / "d.toml"), "--out", str(tmp_path / "out")]
    proc = subprocess.Popen([*cmd, "--workers", "2"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: set[int] = set()
    try:
        # Wait until both workers are inside a Hangs run: PID, CTC and Dies recorded for both patients.
        deadline = time.monotonic() + 120
        recorded = 0
        while time.monotonic() < deadline and recorded < 6:
            workers |= {p for p in _children(proc.pid) if "spawn_main" in _cmdline(p)}
            if (tmp_path / "out" / store.STORE).exists():
                with db(tmp_path / "out") as c:
                    try:
                        recorded = c.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
                    except sqlite3.OperationalError:  # its tables not made yet
                        pass
            time.sleep(0.1)
        assert recorded == 6, "the kill lands while both workers compute"
        workers |= {p for p in _children(proc.pid) if "spawn_main" in _cmdline(p)}
        assert sum(map(_alive, workers)) == 2
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.05)
    assert not any(_alive(p) for p in workers), "no worker outlives the bench"


def test_the_command_line_default_timeout_is_the_librarys():
    import inspect

    from exorehab import cli

    assert inspect.signature(cli.bench).parameters["timeout"].default.default == S.DEFAULT_TIMEOUT_S


def test_an_empty_or_unwritable_out_is_refused_before_any_run(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    suite = S.load(path)
    with pytest.raises(ValueError, match="out: an empty path"):
        S.run(suite, "")
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="is a file, not a folder|cannot make"):
        S.run(suite, blocker / "sub")
