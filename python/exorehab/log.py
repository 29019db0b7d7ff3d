"""Session recordings: read an MCAP file a session wrote (docs/runtime.md,
"Recording") into NumPy arrays named as a trial's, summarise it, export it.

    log = ex.log.read("out/run.mcap")
    log.t, log.q_meas, log.q_des, log.tau       # (N,), (N, n) …
    log.metrics()                               # as Trial.metrics(measure="sensor")
    log.transitions                             # every mode change with its cause
    log.complete                                # False after a crash: the tail after the last chunk is gone

A file cut short (the session killed) is read up to its last whole chunk;
``complete`` is then False and ``problems`` says where it ends. Chunk CRCs
are checked; a corrupt chunk is an error naming the file and the offset.
"""

from __future__ import annotations

import json
import os
import pathlib
from dataclasses import dataclass, field

import numpy as np

from exorehab import metrics

__all__ = ["Recording", "read", "table", "export", "CYCLE_TOPIC", "TRANSITION_TOPIC"]

CYCLE_TOPIC = "/exorehab/cycle"
TRANSITION_TOPIC = "/exorehab/transition"
_JOINT_FIELDS = ("q_meas", "qd_meas", "q_des", "qd_des", "qdd_des", "command", "tau")
_SCALAR_FIELDS = ("cycle", "seq", "status", "wake_jitter_ns", "cycle_ns")
_FLAG_FIELDS = ("controller_failed", "miss", "paused")  # paused: False in older recordings, which lack it


@dataclass
class Recording:
    """One session's record, every cycle (module docs). ``q_meas``…: as a
    trial's; ``tau``: the supervised torque sent to the actuators (on a
    device the applied torque is not known); ``command``: the controller's
    (NaN where it failed); ``mode``, ``fault``: the supervisor's per cycle."""

    path: str
    robot: str
    joint_names: list[str]
    metadata: dict[str, str]
    summary: dict[str, str] | None
    t: np.ndarray
    cycle: np.ndarray
    q_meas: np.ndarray
    qd_meas: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    qdd_des: np.ndarray
    command: np.ndarray
    tau: np.ndarray
    seq: np.ndarray
    status: np.ndarray
    mode: np.ndarray
    fault: np.ndarray
    controller_failed: np.ndarray
    paused: np.ndarray
    wake_jitter_ns: np.ndarray
    cycle_ns: np.ndarray
    miss: np.ndarray
    wrench: np.ndarray | None
    cuff: np.ndarray | None = None
    transitions: list[dict] = field(default_factory=list)
    complete: bool = True
    problems: list[str] = field(default_factory=list)

    @property
    def error(self) -> np.ndarray:
        """q_des − q_meas (rad)."""
        return self.q_des - self.q_meas

    def metrics(self, since_s: float = 0.0) -> dict:
        """Tracking metrics on the measured angle, as ``Trial.metrics(measure="sensor")``,
        from ``since_s`` on (e.g. after the torque ramp)."""
        keep = self.t - (self.t[0] if len(self.t) else 0.0) >= since_s
        if keep.sum() < 2:
            raise ValueError(f"{self.path}: fewer than 2 cycles after {since_s} s")
        out = metrics.tracking_summary(self.q_des[keep], self.q_meas[keep], self.tau[keep], self.joint_names)
        return {**out, "measure": "sensor"}

    def describe(self) -> dict:
        """The summary ``exorehab log show`` prints."""
        n = len(self.t)
        gaps = int(np.sum(np.diff(self.cycle) != 1)) if n > 1 else 0

        def pct(a, p):
            return float(np.percentile(a, p)) / 1e3 if len(a) else float("nan")

        return {
            "path": self.path,
            "robot": self.robot,
            "controller": self.metadata.get("controller", ""),
            "task": self.metadata.get("task", ""),
            "device": self.metadata.get("device", ""),
            "cycles": n,
            "first_cycle": int(self.cycle[0]) if n else None,
            "last_cycle": int(self.cycle[-1]) if n else None,
            "cycle_gaps": gaps,
            "duration_s": float(self.t[-1] - self.t[0]) if n else 0.0,
            "misses": int(self.miss.sum()),
            "wake_jitter_p99_us": pct(self.wake_jitter_ns, 99),
            "cycle_p99_us": pct(self.cycle_ns, 99),
            "cycle_max_us": float(self.cycle_ns.max()) / 1e3 if n else float("nan"),
            "final_mode": str(self.mode[-1]) if n else "",
            "fault": next((str(f) for f in self.fault[::-1] if f), ""),
            "dropped": int(self.summary.get("dropped", 0)) if self.summary else None,
            "complete": self.complete,
            "problems": self.problems,
        }


def _records(path: pathlib.Path):
    """Every record of the file, inner records of chunks included, and the
    problem that ended the read early (None when the file is whole)."""
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader

    from exorehab.schema import open_user_file

    out = []
    with open_user_file(path, "recording") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                out.append(rec)
        except (McapError, EOFError) as e:  # the tail of a file cut short
            pos = f.tell()
            return out, f"ends at byte {pos} inside a record ({type(e).__name__}: {e}); read up to the last whole one"
        except Exception as e:  # a CRC mismatch or a broken chunk
            if "crc" in str(e).lower():
                raise ValueError(f"{path}: corrupt chunk ({e})") from e
            pos = f.tell()
            return out, f"ends at byte {pos} inside a record ({type(e).__name__}: {e}); read up to the last whole one"
    return out, None


def read(path) -> Recording:
    """Read a session's MCAP file (module docs)."""
    from mcap.records import Channel, DataEnd, Footer, Message, Metadata

    p = pathlib.Path(path)
    records, problem = _records(p)
    channels: dict[int, str] = {}
    meta: dict[str, dict[str, str]] = {}
    cycles: list[dict] = []
    transitions: list[dict] = []
    ended = False
    for rec in records:
        if isinstance(rec, Channel):
            channels[rec.id] = rec.topic
        elif isinstance(rec, Metadata):
            meta[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Message):
            topic = channels.get(rec.channel_id)
            if topic == CYCLE_TOPIC:
                cycles.append(json.loads(rec.data))
            elif topic == TRANSITION_TOPIC:
                transitions.append(json.loads(rec.data))
        elif isinstance(rec, (DataEnd, Footer)):
            ended = True
    if "session" not in meta:
        raise ValueError(f"{p}: not a session recording (no 'session' metadata)")
    session = meta["session"]
    names = json.loads(session.get("joint_names", "[]"))
    n = len(names)
    problems = [] if problem is None else [problem]
    complete = problem is None and ended and "summary" in meta
    if problem is None and not complete:
        problems.append("no summary: the session did not close the file")
    if "summary" in meta and int(meta["summary"].get("cycles", len(cycles))) != len(cycles):
        problems.append(f"the summary counts {meta['summary']['cycles']} cycles, the file holds {len(cycles)}")
        complete = False

    def joint_array(key):
        a = np.full((len(cycles), n), np.nan)
        for i, c in enumerate(cycles):
            v = c[key]
            if len(v) != n:
                raise ValueError(f"{p}: cycle {c.get('cycle')} has {len(v)} values of {key}, expected {n}")
            a[i] = [np.nan if x is None else x for x in v]
        return a

    def wrench_array(key):
        if not (cycles and cycles[0].get(key) is not None):
            return None
        return np.array([c[key] if c.get(key) is not None else [np.nan] * 6 for c in cycles], float)

    return Recording(
        path=str(p),
        robot=session.get("robot", ""),
        joint_names=names,
        metadata=session,
        summary=meta.get("summary"),
        t=np.array([c["t"] for c in cycles], float),
        **{k: joint_array(k) for k in _JOINT_FIELDS},
        # Unsigned as recorded (u64, the status word u32): a device's sequence may pass 2^63.
        **{k: np.array([c[k] for c in cycles], np.uint64) for k in _SCALAR_FIELDS},
        **{k: np.array([c.get(k, False) for c in cycles], bool) for k in _FLAG_FIELDS},
        mode=np.array([c["mode"] for c in cycles], dtype=object),
        fault=np.array([c["fault"] or "" for c in cycles], dtype=object),
        wrench=wrench_array("wrench"),
        cuff=wrench_array("cuff"),
        transitions=transitions,
        complete=complete,
        problems=problems,
    )


def table(log: Recording) -> dict[str, np.ndarray]:
    """One column per scalar: ``t``, ``cycle``, …, ``q_meas.<joint>`` … (for CSV and Parquet)."""
    cols: dict[str, np.ndarray] = {"t": log.t, "cycle": log.cycle}
    for k in _JOINT_FIELDS:
        a = getattr(log, k)
        for j, name in enumerate(log.joint_names):
            cols[f"{k}.{name}"] = a[:, j]
    for key in ("wrench", "cuff"):
        w = getattr(log, key)
        if w is not None:
            for j, axis in enumerate(("fx", "fy", "fz", "tx", "ty", "tz")):
                cols[f"{key}.{axis}"] = w[:, j]
    for k in (*_SCALAR_FIELDS[1:], *_FLAG_FIELDS):
        cols[k] = getattr(log, k)
    cols["mode"] = log.mode.astype(str)
    cols["fault"] = log.fault.astype(str)
    return cols


def check_export(out) -> pathlib.Path:
    """An export path: ``.csv`` or ``.parquet``, in a folder that can be written (checked before any reading)."""
    from exorehab.schema import output_file

    path = output_file(out, "export file", force=True)  # an export is replaced whole
    if path.suffix not in (".csv", ".parquet"):
        raise ValueError(f"export: {path} must end in .csv or .parquet")
    return path


def export(log: Recording, out) -> pathlib.Path:
    """Write ``table(log)`` to ``out``: ``.csv`` or ``.parquet`` (pyarrow)."""
    import pyarrow as pa

    out = check_export(out)
    t = pa.table(table(log))
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")  # written whole, then renamed: never a half file
    try:
        if out.suffix == ".parquet":
            import pyarrow.parquet as pq

            pq.write_table(t, tmp)
        else:
            import pyarrow.csv as pcsv

            pcsv.write_csv(t, tmp)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out
