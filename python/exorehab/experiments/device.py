"""An experiment file against a device: ``exorehab run FILE --device DEV``.

Every (task, controller) of the file runs as a real-time session on the
device ("sim": the simulated robot under the file's scenario and seed;
"udp://HOST:PORT": a device speaking the protocol), behind the supervisor,
recorded to ``OUT/sessions/TASK__CONTROLLER.mcap``. The metrics are the
file's, on the measured angle (a device's true angle is not known), from
the recordings, whatever their timing: the session's clock is its cycle
count, and cycles missing from a recording (its writer fell behind and
dropped them) are filled by linear interpolation on the cycle grid before
any metric, so a spectrum's uniform sampling holds. ``OUT/metrics.csv`` has
the batch runner's columns with subject ``device``, and ``OUT/sessions.csv``
says how each session ended and how its link went: readings that came late,
readings repeated for want of a fresh one, readings lost (sequence gaps),
cycles missing from the recording.

What a device cannot do is refused before anything runs, naming the task:
active tasks (a virtual patient pushing) and impulses (a simulated push);
the file's subjects are not used (whoever wears the device is the
subject). A controller's active mode runs, on the device's F/T reading. On a UDP
device every task must start where the arm rests (the supervisor refuses a
distant start rather than swinging the arm): serve the emulator with
``--task`` or order the tasks so each starts where the last ended.
"""

from __future__ import annotations

import csv
import math
import pathlib
import time

import numpy as np

from exorehab import controllers, metrics, robots
from exorehab.experiments.run import controller_trial
from exorehab.experiments.spec import Experiment
from exorehab.log import read
from exorehab.runtime import Session
from exorehab.scenario import Scenario
from exorehab.schema import output_dir
from exorehab.simulation import Trial


def _check(exp: Experiment) -> None:
    for spec in exp.tasks:
        if spec.patient is not None:
            raise ValueError(f"{exp.name}: task {spec.name!r} is active (a virtual patient); a device cannot run it")
        if spec.impulse is not None:
            raise ValueError(f"{exp.name}: task {spec.name!r} has a simulated impulse; a device cannot run it")


#: Bit 31 of the recorded status word: the runtime's own mark of a reading
#: that came more than a period plus ``udp::LATE_S`` after the one before
#: (``device::status::LATE``).
LATE_BIT = 1 << 31


def link_counts(log) -> dict:
    """How a recorded session's link went: ``late`` readings, ``repeated``
    readings (no fresh one in time, the last one again), ``lost`` readings
    (sequence gaps) and ``unrecorded`` cycles (missing from the recording)."""
    seq = log.seq.astype(np.uint64)
    step = np.diff(seq)  # uint64 wraps as the device's sequence may
    cyc = log.cycle.astype(np.int64)
    return {
        "late": int(np.count_nonzero(log.status.astype(np.uint64) & np.uint64(LATE_BIT))),
        "repeated": int(np.count_nonzero(step == 0)),
        "lost": int(np.sum(np.where((step > 1) & (step < np.uint64(1 << 62)), step - np.uint64(1), 0))),
        "unrecorded": int(np.sum(np.diff(cyc) - 1)) if len(cyc) > 1 else 0,
    }


def on_cycle_grid(log):
    """The recording with every cycle between its first and last: cycles it
    lacks are filled by linear interpolation of each array over the cycle
    index (their flags and status as the cycle before)."""
    import dataclasses

    cyc = log.cycle.astype(np.int64)
    full = np.arange(cyc[0], cyc[-1] + 1) if len(cyc) else cyc
    if len(full) == len(cyc):
        return log
    arrays = {}
    for f in dataclasses.fields(log):
        v = getattr(log, f.name)
        if not (isinstance(v, np.ndarray) and len(v) == len(cyc)) or f.name == "cycle":
            continue
        if v.dtype.kind == "f":
            cols = v.reshape(len(cyc), -1)
            out = np.stack([np.interp(full, cyc, cols[:, j]) for j in range(cols.shape[1])], axis=1)
            arrays[f.name] = out.reshape((len(full), *v.shape[1:]))
        else:  # flags, status, sequence, mode: the last recorded value
            idx = np.searchsorted(cyc, full, side="right") - 1
            arrays[f.name] = v[idx]
    return dataclasses.replace(log, cycle=full, **arrays)


def _trial(robot, log, seconds: float) -> Trial:
    """The task's time of a recording (its torque ramp in included, the ramp
    out after it not) as a Trial (true angle = measured: all a device knows),
    on the cycle grid (:func:`on_cycle_grid`)."""
    log = on_cycle_grid(log)
    keep = log.t < seconds - 1e-9
    n = int(keep.sum())
    log = _cut(log, keep)
    return Trial(
        robot=robot.name,
        joint_names=log.joint_names,
        t=log.t - log.t[0],
        q=log.q_meas,
        qd=log.qd_meas,
        q_meas=log.q_meas,
        qd_meas=log.qd_meas,
        q_des=log.q_des,
        qd_des=log.qd_des,
        qdd_des=log.qdd_des,
        tau=log.tau,
        command=log.command,
        x=np.full((n, 3), np.nan),
        wrench=log.wrench if log.wrench is not None else np.zeros((n, 6)),
        control_rate_hz=float("nan"),
        plant_rate_hz=float("nan"),
    )


def _cut(log, keep):
    import dataclasses

    arrays = {
        f.name: getattr(log, f.name)[keep]
        for f in dataclasses.fields(log)
        if isinstance(getattr(log, f.name), np.ndarray) and len(getattr(log, f.name)) == len(keep)
    }
    return dataclasses.replace(log, **arrays)


def run_on_device(exp: Experiment, out, device: str, quick: bool = False, fifo: bool = False, progress=None) -> dict:
    """Run every (task, controller) of ``exp`` on ``device`` (module docs)."""
    _check(exp)
    out = output_dir(out, "output folder")
    sessions_dir = out / "sessions"
    sessions_dir.mkdir(parents=True, exist_ok=True)
    robot = robots.by_name(exp.robot)
    scen = Scenario.load(exp.scenario)
    rows, ends = [], []
    total = len(exp.tasks) * len(exp.controllers)
    done = 0
    for spec in exp.tasks:
        if quick and not spec.cartesian:
            spec = spec.model_copy(update={"duration_s": min(spec.duration_s or 0.0, 2.0)})
        task = spec.build(robot)
        for cs in exp.controllers:
            ctl = controllers.by_name(cs.name, **cs.params)
            cspec, ctask, active = controller_trial(robot, spec, cs, task)
            path = sessions_dir / f"{spec.name}__{cs.key}.mcap"
            if path.exists():
                path.unlink()  # this folder is the runner's output; a rerun replaces it whole
            s = Session(
                robot,
                ctl,
                ctask,
                device=device,
                seconds=None,  # the task's duration
                scenario=scen,
                seed=exp.seed,
                fifo=fifo,
                record=path,
                task_name=spec.name,
                mode=active["mode"],
            ).start()
            outcome = s.wait()
            log = read(path)
            link = link_counts(log)
            ends.append(
                (
                    spec.name,
                    cs.key,
                    outcome["mode"],
                    outcome["fault"] or "",
                    outcome["cycles"],
                    outcome["misses"],
                    outcome["record"]["dropped"],
                    link["late"],
                    link["repeated"],
                    link["lost"],
                    link["unrecorded"],
                    str(path.relative_to(out)),
                )
            )
            trial = _trial(robot, log, s.seconds)
            if spec.cartesian:  # joint metrics only: the handle's path needs the true pose
                y = trial.q_meas
                for joint in spec.joints:
                    i = trial.joint_names.index(joint)
                    for name in exp.metrics:
                        if name in metrics.TRACKING:
                            value = float(getattr(metrics, name)(trial.q_des[:, i], y[:, i]))
                            rows.append((exp.name, spec.name, "device", cs.key, joint, name, value))
            else:
                for joint, metric, value in metrics.trial_metrics(exp, cspec, ctask, trial, robot):
                    rows.append((exp.name, spec.name, "device", cs.key, joint, metric, value))
            done += 1
            if progress:
                progress(done, total, f"{spec.name} {cs.key}: {outcome['mode']}")
            if device != "sim":
                time.sleep(0.2)  # the device's own watchdog settles before the next handshake
    _write(
        out / "metrics.csv",
        ["experiment", "task", "subject", "controller", "joint", "metric", "value", "measured_on"],
        [[*r, "sensor"] for r in rows],
    )
    _write(
        out / "sessions.csv",
        [
            "task",
            "controller",
            "mode",
            "fault",
            "cycles",
            "misses",
            "dropped",
            "late",
            "repeated",
            "lost",
            "unrecorded",
            "record",
        ],
        ends,
    )
    return {"rows": rows, "sessions": ends, "out": str(out)}


def _write(path: pathlib.Path, header, rows) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows([(f"{v:.12g}" if isinstance(v, float) and math.isfinite(v) else v) for v in r] for r in rows)
    tmp.replace(path)
