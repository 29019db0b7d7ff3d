"""A trial's time series out of and back into Python: pandas DataFrames
(wide and long), Parquet files, and ``load_trial``.

Everything here is derived from one table, :data:`SIGNALS`: each array of
:class:`~exorehab.simulation.Trial` with its unit and its channels (the
joints, x/y/z, a wrench's fx…tz). The wide frame has one column per channel,
``SIGNAL.CHANNEL`` (``q.elbow_fe``, ``wrench.fz``, ``log.W_norm``), indexed
by ``t``; the units are in ``df.attrs["units"]`` and the trial's scalars in
``df.attrs["trial"]``. A Parquet file holds the wide frame, its units and
the trial's scalars (schema metadata ``exorehab.trial``), written to a
temporary file and renamed, so a file is whole or absent; ``load_trial``
gives the same trial back, bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

    from exorehab.simulation import Trial

__all__ = ["SIGNALS", "to_dataframe", "save", "load_trial"]

XYZ = ("x", "y", "z")
WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")
CARTESIAN = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")

#: Every array of a trial: (name, unit, channels). "joints" stands for the
#: robot's joint names; optional arrays (None in a trial without them) are
#: left out of its frame. The controller's internal signals (``log``) follow
#: as ``log.NAME`` without a unit.
SIGNALS: tuple[tuple[str, str, str | tuple[str, ...]], ...] = (
    ("q", "rad", "joints"),
    ("qd", "rad/s", "joints"),
    ("q_meas", "rad", "joints"),
    ("qd_meas", "rad/s", "joints"),
    ("q_des", "rad", "joints"),
    ("qd_des", "rad/s", "joints"),
    ("qdd_des", "rad/s^2", "joints"),
    ("tau", "N*m", "joints"),
    ("command", "N*m", "joints"),
    ("x", "m", XYZ),
    ("wrench", "N, N*m", WRENCH),
    ("cuff", "N, N*m", WRENCH),
    ("x_des", "m, m/s, m/s^2", CARTESIAN),
    ("camera", "m", XYZ),
    ("patient_force", "N", XYZ),
    ("intended", "m", XYZ),
)

#: The trial's scalar fields that a file keeps beside its arrays.
SCALARS = ("robot", "joint_names", "control_rate_hz", "plant_rate_hz", "record_every", "instability")
META_KEY = b"exorehab.trial"
FORMAT = 1


def _channels(trial: Trial, channels) -> tuple[str, ...]:
    return tuple(trial.joint_names) if channels == "joints" else channels


def _scalars(trial: Trial) -> dict:
    return {k: getattr(trial, k) for k in SCALARS}


def _columns(trial: Trial) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    cols: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for name, unit, channels in SIGNALS:
        a = getattr(trial, name)
        if a is None:
            continue
        for k, ch in enumerate(_channels(trial, channels)):
            cols[f"{name}.{ch}"] = a[:, k]
            units[f"{name}.{ch}"] = unit
    for name, a in trial.log.items():
        cols[f"log.{name}"] = a
        units[f"log.{name}"] = ""
    return cols, units


def to_dataframe(trial: Trial, form: Literal["wide", "long"] = "wide") -> pd.DataFrame:
    """The trial as a DataFrame: "wide" (index ``t`` in s, a column per
    channel, units in ``attrs["units"]``) or "long" (columns t, signal,
    channel, value, unit: one row per sample and channel, for seaborn or a
    group-by)."""
    import pandas as pd

    if form not in ("wide", "long"):
        raise ValueError(f"form: {form!r} must be 'wide' or 'long'")
    cols, units = _columns(trial)
    if form == "wide":
        wide = pd.DataFrame(cols, index=pd.Index(trial.t, name="t"))
        wide.attrs = {"units": {"t": "s", **units}, "trial": _scalars(trial)}
        return wide
    # Built column by column from the arrays (a melt of the wide frame splits every row's name: ~40× slower).
    names = list(cols)
    n = len(trial.t)

    def category(labels):
        cats = list(dict.fromkeys(labels))
        codes = np.repeat(np.array([cats.index(x) for x in labels], dtype=np.int32), n)
        return pd.Categorical.from_codes(codes, categories=cats)

    long = pd.DataFrame(
        {
            "t": np.tile(trial.t, len(names)),
            "signal": category([c.split(".", 1)[0] for c in names]),
            "channel": category([c.split(".", 1)[1] for c in names]),
            "value": np.concatenate([cols[c] for c in names]) if names else np.array([]),
            "unit": category([units[c] for c in names]),
        }
    )
    long.attrs = {"trial": _scalars(trial)}
    return long


def save(trial: Trial, path, robot=None) -> pathlib.Path:
    """Write the trial to ``path``: ``.parquet`` (zstd, every array, whole or
    not at all; ``load_trial`` reads it back) or ``.mcap`` (a session
    recording's topics: what the controller saw, the reference, its command,
    the applied torque, the F/T readings, the links' poses and the URDF, so
    Foxglove shows a simulated trial and a real session alike, the arm in 3D
    included; ``ex.log.read`` reads it; never overwritten, as a recording).
    ``robot`` (the trial's, default the built-in of that name) gives the
    MCAP file its kinematics and URDF."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = pathlib.Path(path)
    if path.suffix not in (".parquet", ".mcap"):
        raise ValueError(f"{path}: a trial is saved as .parquet or .mcap")
    if not path.parent.is_dir():
        raise ValueError(f"{path}: folder {path.parent} does not exist")
    if path.suffix == ".mcap":
        return _save_mcap(trial, path, robot)
    cols, units = _columns(trial)
    table = pa.table({"t": trial.t, **cols})
    meta = {"format": FORMAT, "trial": _scalars(trial), "units": units, "log": list(trial.log)}
    table = table.replace_schema_metadata({META_KEY: json.dumps(meta).encode()})
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp, compression="zstd")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _save_mcap(trial: Trial, path: pathlib.Path, robot) -> pathlib.Path:
    from exorehab import _core, robots

    if robot is None:
        try:
            robot = robots.by_name(trial.robot)
        except ValueError:
            raise ValueError(
                f"{path}: robot {trial.robot!r} is not built in; pass it: trial.save(path, robot=...)"
            ) from None
    if list(robot.joint_names) != list(trial.joint_names):
        raise ValueError(f"{path}: robot {robot.name!r} has joints {robot.joint_names}, the trial {trial.joint_names}")
    arrays: dict[str, np.ndarray | None] = {"t": np.ascontiguousarray(trial.t, dtype=np.float64)}
    for name in ("q_meas", "qd_meas", "q_des", "qd_des", "qdd_des", "command", "tau"):
        arrays[name] = np.ascontiguousarray(getattr(trial, name), dtype=np.float64)
    for name in ("wrench", "cuff"):
        a = getattr(trial, name)
        arrays[name] = None if a is None else np.ascontiguousarray(a, dtype=np.float64)
    from exorehab import __version__

    # The session metadata's keys (exorehab.runtime), with what a trial knows.
    metadata = {
        "robot": trial.robot,
        "joint_names": json.dumps(list(trial.joint_names)),
        "device": "simulated trial (ex.simulate)",
        "control_rate_hz": repr(float(trial.control_rate_hz)),
        "record_every": str(trial.record_every),
        "instability": trial.instability,
        "exorehab": __version__,
    }
    rate = trial.control_rate_hz / trial.record_every
    summary = _core.write_trial_mcap(robot, str(path), rate, arrays, metadata, robot.to_urdf())
    if summary["cycles"] != len(trial.t) or summary["dropped"]:
        raise RuntimeError(f"{path}: {summary['cycles']} of {len(trial.t)} samples written")
    return path


def load_trial(path) -> Trial:
    """A trial saved by :func:`save` (``Trial.save``) as Parquet, as it was.
    (An ``.mcap`` trial holds what a session recording does: ``ex.log.read``.)"""
    import pyarrow.parquet as pq

    from exorehab.simulation import Trial

    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    if path.suffix == ".mcap":
        raise ValueError(f"{path}: an MCAP trial holds a session recording's topics; read it with ex.log.read")
    try:
        table = pq.read_table(path)
    except Exception as e:  # pyarrow's errors have no common base class
        raise ValueError(f"{path}: not a Parquet file ({e})") from None
    raw = (table.schema.metadata or {}).get(META_KEY)
    if raw is None:
        raise ValueError(f"{path}: a Parquet file, but not an exorehab trial (no {META_KEY.decode()} metadata)")
    meta = json.loads(raw)
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: trial file format {meta.get('format')!r}, this version reads {FORMAT}")
    scalars = meta["trial"]
    data = {name: table.column(name).to_numpy() for name in table.column_names}
    fields: dict = {"t": data.pop("t")}
    for name, _, channels in SIGNALS:
        chans = scalars["joint_names"] if channels == "joints" else channels
        keys = [f"{name}.{ch}" for ch in chans]
        fields[name] = np.column_stack([data.pop(k) for k in keys]) if keys[0] in data else None
    log = {name: data.pop(f"log.{name}") for name in meta["log"]}
    if data:
        raise ValueError(f"{path}: columns this version does not know: {sorted(data)}")
    known = {f.name for f in dataclasses.fields(Trial)}
    return Trial(**{k: v for k, v in scalars.items() if k in known}, **fields, log=log)
