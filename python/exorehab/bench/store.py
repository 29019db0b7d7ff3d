"""The results store of a bench folder: one SQLite file (``bench.sqlite``,
WAL journal), written by one process at a time, one transaction per run.

- **One transaction per run**: a run's metric rows and its status (done or
  failed, with the reason) are committed together, keyed by the run's key
  (robot, task, subject, scenario, controller), so a kill at any point leaves
  every run either wholly recorded or absent — never half, never twice.
- **One writer**: ``bench.lock`` is held with ``flock`` for the whole bench
  (runs and export). The kernel releases it when its holder dies, even by
  ``kill -9``; a second bench into the same folder is refused meanwhile.
- **One configuration**: the suite as resolved into runs (every run's
  description: task, scenario, subject, controller, seed) is hashed and
  stored; a bench whose runs differ is refused rather than mixed in.
- **Never someone else's files**: a folder that has files but no store is
  refused, never overwritten.
- **Exports** (``results.csv``, ``failures.csv``, ``results.parquet``,
  ``leaderboard.md``, ``report.html``) are written from the store atomically
  (a temporary file in the folder, fsync, rename, fsync of the folder), rows
  in a canonical order, so the files are byte-identical whatever the number
  of workers or the order in which runs finished.
"""

from __future__ import annotations

import csv
import dataclasses
import fcntl
import hashlib
import io
import json
import math
import os
import pathlib
import sqlite3

from exorehab import metrics

STORE = "bench.sqlite"
LOCK = "bench.lock"
EXPORTS = ("results.csv", "failures.csv", "results.parquet", "leaderboard.md", "report.html")
#: Files of ours in a bench folder (SQLite's WAL and shared-memory files beside the store).
OURS = (STORE, f"{STORE}-wal", f"{STORE}-shm", LOCK, *EXPORTS)
FORMAT = "1"

# ``measured_on``: what the row is computed on (``metrics.measured_on``; a
# suite's tracking error is on the measured angle, as the documents report).
COLUMNS = ["suite", "robot", "task", "subject", "scenario", "controller", "joint", "metric", "value", "measured_on"]
KEY = ("robot", "task", "subject", "scenario", "controller")
FAILURE_COLUMNS = [*KEY, "reason"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS runs (
    robot TEXT NOT NULL, task TEXT NOT NULL, subject TEXT NOT NULL, scenario TEXT NOT NULL,
    controller TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    reason TEXT NOT NULL,
    n_rows INTEGER NOT NULL,
    attempts INTEGER NOT NULL,
    PRIMARY KEY (robot, task, subject, scenario, controller)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS results (
    robot TEXT NOT NULL, task TEXT NOT NULL, subject TEXT NOT NULL, scenario TEXT NOT NULL,
    controller TEXT NOT NULL, joint TEXT NOT NULL, metric TEXT NOT NULL,
    value REAL,  -- NULL is nan (SQLite has no nan)
    measured_on TEXT NOT NULL,
    PRIMARY KEY (robot, task, subject, scenario, controller, joint, metric)
) WITHOUT ROWID;
"""
_WHERE_KEY = " AND ".join(f"{k} = ?" for k in KEY)


class BenchError(ValueError):
    """A bench folder that cannot be used as asked: one line naming the
    folder, what is wrong and what to do (the command line prints it, exit 2)."""


def _plain(x):
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    return x


def configuration(suite, runs: list[dict], quick: bool) -> dict:
    """What a bench folder holds the results of: the suite's name, seed,
    population and entries (for the message when they differ) and every
    planned run's full description (hashed: it decides every result)."""
    return {
        "format": FORMAT,
        "suite": suite.name,
        "seed": suite.seed,
        "quick": quick,
        "population": _plain(suite.population.model_dump()),
        "entries": _plain([e.model_dump() for e in suite.entries]),
        "runs": _plain(runs),
    }


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def config_hash(config: dict) -> str:
    return hashlib.sha256(_canonical({"format": config["format"], "runs": config["runs"]}).encode()).hexdigest()


def _differences(old: dict, new: dict) -> str:
    """What differs between two configurations, in a few words."""
    parts = []
    for k in ("suite", "seed", "quick"):
        if old.get(k) != new.get(k):
            parts.append(f"{k} {old.get(k)!r} → {new.get(k)!r}")
    a, b = old.get("population", {}), new.get("population", {})
    parts += [f"population.{k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    ea = {e.get("robot"): e for e in old.get("entries", [])}
    eb = {e.get("robot"): e for e in new.get("entries", [])}
    for robot in sorted(set(ea) | set(eb), key=str):
        if robot not in eb:
            parts.append(f"entry {robot} removed")
        elif robot not in ea:
            parts.append(f"entry {robot} added")
        elif ea[robot] != eb[robot]:
            fields = [k for k in sorted(set(ea[robot]) | set(eb[robot])) if ea[robot].get(k) != eb[robot].get(k)]
            parts.append(f"{robot}'s {' and '.join(fields)}")
    if not parts:
        a, b = len(old.get("runs", [])), len(new.get("runs", []))
        parts.append(f"its runs ({a} → {b})" if a != b else "the runs it plans (another exorehab version?)")
    return ", ".join(parts)


def fsync_dir(path: pathlib.Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path, data: bytes | str) -> None:
    """``path`` replaced by ``data`` in one step: a temporary file in the same
    folder, fsync, rename over ``path``, fsync of the folder. A reader (or a
    kill) sees the old file or the new one, never part of one."""
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    raw = data.encode() if isinstance(data, str) else data
    try:
        with open(tmp, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(path.parent)


def _is_temp(name: str) -> bool:
    return name.startswith(".") and name.endswith(".tmp") and name[1:].split(".")[0] in {e.split(".")[0] for e in OURS}


def check_not_foreign(out: pathlib.Path) -> None:
    """Refuse a folder that has files but no store of ours (someone else's, or
    an older exorehab's): nothing in it is overwritten."""
    if not out.exists():
        return
    if not out.is_dir():
        raise BenchError(f"{out}: not a folder; use another --out")
    if (out / STORE).exists():
        return
    journal = (LOCK, f"{STORE}-wal", f"{STORE}-shm")  # ours by their names alone
    foreign = sorted(p.name for p in out.iterdir() if p.name not in journal and not _is_temp(p.name))
    if foreign:
        shown = ", ".join(foreign[:3]) + (", …" if len(foreign) > 3 else "")
        raise BenchError(
            f"{out}: has files this bench did not write ({shown}) and no {STORE} (someone else's, or an older "
            "exorehab's); nothing was changed: use another --out (a new or empty folder)"
        )


class Lock:
    """``DIR/bench.lock`` held with ``flock(LOCK_EX | LOCK_NB)`` until closed;
    the kernel releases it when the process dies, however it dies."""

    def __init__(self, out: pathlib.Path):
        self.path = out / LOCK
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.pread(self.fd, 64, 0).decode(errors="replace").strip()
            finally:
                os.close(self.fd)
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise BenchError(
                f"{out}: another exorehab bench{who} is writing there; wait for it to finish "
                "(then run again to resume) or use another --out"
            ) from None
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, f"{os.getpid()}\n".encode(), 0)

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)  # releases the flock
            self.fd = -1


class Store:
    """The results of one bench folder (open with :func:`open_store`)."""

    def __init__(self, out: pathlib.Path, db: sqlite3.Connection, suite_name: str):
        self.out, self.db, self.suite_name = out, db, suite_name

    # -- reading -----------------------------------------------------------
    def statuses(self) -> dict[tuple, tuple[str, str]]:
        """run key → (status, reason)."""
        rows = self.db.execute(f"SELECT {', '.join(KEY)}, status, reason FROM runs").fetchall()
        return {tuple(r[:5]): (r[5], r[6]) for r in rows}

    def rows(self) -> list[list]:
        """Every metric row (the columns of ``COLUMNS``), in the canonical order."""
        cur = self.db.execute(f"SELECT {', '.join(KEY)}, joint, metric, value, measured_on FROM results")
        body = [[self.suite_name, *r[:7], math.nan if r[7] is None else float(r[7]), r[8]] for r in cur]
        body.sort(key=lambda r: tuple(r[:8]))
        return body

    def failures(self) -> list[list[str]]:
        cur = self.db.execute(f"SELECT {', '.join(KEY)}, reason FROM runs WHERE status = 'failed'")
        return sorted([list(r) for r in cur])

    # -- writing -----------------------------------------------------------
    def record(self, key: tuple, rows: list[tuple[str, str, float]], reason: str) -> None:
        """One run's rows and status, in one transaction (``reason``: why it failed, "" if it did not)."""
        status = "failed" if reason else "done"
        data = [
            (*key, joint, metric, None if math.isnan(float(value)) else float(value), on)
            for joint, metric, value in rows
            for on in [metrics.measured_on(metric, metrics.SUITE_MEASURE)]
        ]
        db = self.db
        db.execute("BEGIN IMMEDIATE")
        try:
            db.execute(f"DELETE FROM results WHERE {_WHERE_KEY}", key)
            db.executemany("INSERT INTO results VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", data)
            db.execute(
                "INSERT INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, 1) ON CONFLICT DO UPDATE SET "
                "status = excluded.status, reason = excluded.reason, n_rows = excluded.n_rows, "
                "attempts = runs.attempts + 1",
                (*key, status, reason, len(data)),
            )
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise

    def repair(self, planned: set[tuple]) -> list[tuple]:
        """Check the store; drop what is inconsistent so that it is redone: a
        run whose rows are not all there (its row count differs from the one
        committed with it), rows of no recorded run, runs not in the plan.
        Returns the keys of the recorded runs dropped."""
        check = self.db.execute("PRAGMA quick_check").fetchone()[0]
        if check != "ok":
            raise BenchError(
                f"{self.out / STORE}: the store is damaged ({check}); use --fresh to start again, or another --out"
            )
        counts = {
            tuple(r[:5]): r[5]
            for r in self.db.execute(f"SELECT {', '.join(KEY)}, COUNT(*) FROM results GROUP BY {', '.join(KEY)}")
        }
        recorded = {tuple(r[:5]): r[5] for r in self.db.execute(f"SELECT {', '.join(KEY)}, n_rows FROM runs")}
        bad = sorted(k for k, n in recorded.items() if counts.get(k, 0) != n or k not in planned)
        orphans = sorted(k for k in counts if k not in recorded)
        if bad or orphans:
            db = self.db
            db.execute("BEGIN IMMEDIATE")
            try:
                for k in bad + orphans:
                    db.execute(f"DELETE FROM results WHERE {_WHERE_KEY}", k)
                    db.execute(f"DELETE FROM runs WHERE {_WHERE_KEY}", k)
                db.execute("COMMIT")
            except BaseException:
                db.execute("ROLLBACK")
                raise
        return bad

    # -- export ------------------------------------------------------------
    def export(self) -> dict[str, pathlib.Path]:
        """results.csv, failures.csv and results.parquet from the store, atomically."""
        body = self.rows()
        buf = io.StringIO(newline="")
        w = csv.writer(buf)
        w.writerow(COLUMNS)
        w.writerows([*r[:8], repr(r[8]), r[9]] for r in body)
        write_atomic(self.out / "results.csv", buf.getvalue())
        buf = io.StringIO(newline="")
        w = csv.writer(buf)
        w.writerow(FAILURE_COLUMNS)
        w.writerows(self.failures())
        write_atomic(self.out / "failures.csv", buf.getvalue())
        write_atomic(self.out / "results.parquet", _parquet(body))
        return {name: self.out / name for name in ("results.csv", "failures.csv", "results.parquet")}

    def close(self) -> None:
        self.db.close()


def _parquet(body: list[list]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {name: [r[i] for r in body] for i, name in enumerate(COLUMNS)}
    table = pa.table(
        {name: pa.array(v, type=pa.float64() if name == "value" else pa.string()) for name, v in cols.items()}
    )
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def open_store(out: pathlib.Path, config: dict, fresh: bool = False) -> Store:
    """The store of ``out`` (created if there is none), checked to hold this
    configuration's results. The caller holds the folder's :class:`Lock`.
    ``fresh``: discard the results already there (only our own files)."""
    path = out / STORE
    if fresh:  # the store after the exports (a kill in between leaves a store, not "foreign" exports), then its journal
        for name in (*EXPORTS, STORE, f"{STORE}-wal", f"{STORE}-shm"):
            (out / name).unlink(missing_ok=True)
    for p in out.iterdir():  # an export's temporary file left by a killed bench
        if _is_temp(p.name):
            p.unlink(missing_ok=True)
    existed = path.exists()
    if not existed:  # a journal left without its store (a kill during --fresh) must not be replayed into a new one
        for name in (f"{STORE}-wal", f"{STORE}-shm"):
            (out / name).unlink(missing_ok=True)
    try:
        db = sqlite3.connect(path, isolation_level=None, timeout=30)
        db.execute("PRAGMA journal_mode = WAL")
        db.execute("PRAGMA synchronous = FULL")  # a committed run survives a power cut too
        db.executescript(_SCHEMA)
        meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
    except sqlite3.DatabaseError as e:
        raise BenchError(f"{path}: not a bench store ({e}); use another --out, or --fresh to replace it") from None
    digest = config_hash(config)
    if not meta:
        if existed and db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]:
            raise BenchError(f"{path}: a store without its configuration; use --fresh to start again, or another --out")
        db.execute("BEGIN IMMEDIATE")
        db.executemany(
            "INSERT INTO meta VALUES (?, ?)",
            [("format", FORMAT), ("config_hash", digest), ("config", _canonical(config))],
        )
        db.execute("COMMIT")
        fsync_dir(out)
    elif meta.get("format") != FORMAT:
        db.close()
        raise BenchError(
            f"{path}: written by another exorehab version (store format {meta.get('format')}); "
            "use another --out, or --fresh to discard its results"
        )
    elif meta.get("config_hash") != digest:
        db.close()
        what = _differences(json.loads(meta.get("config", "{}")), config)
        raise BenchError(
            f"{out}: holds the results of another configuration of the suite (it differs in {what}); "
            "use another --out, or --fresh to discard them"
        )
    return Store(out, db, config["suite"])
