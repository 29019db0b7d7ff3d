"""The plant integrator's convergence study: what each robot's plant rate
costs and what it changes in the trials' metrics.

Every run of the default suite's default scenario on the robot's document
tasks (every controller, the first ``subjects`` patients; the suite's seeds)
is run with the plant's RK4 at several rates, and each run's metrics are
compared with the same run at :data:`REFERENCE_HZ` (50 kHz). The closed
loops are sensitive: quantised sensors, noise and saturation make two
accurate integrations of one run part by more than their truncation error.
That spread is measured, not assumed: the run at :data:`FLOOR_HZ` (20 kHz)
against the reference is the *floor*, the difference no plant rate can
remove. A rate is *converged* when its median and 90th-percentile relative
errors are within :data:`FLOOR_FACTOR` × the floor's (or within
:data:`ABS_TOLERANCE`), and it fails no run
the reference does not (:func:`converged_rate`); each robot's default plant
rate is its lowest converged rate (crates/core/src/world/scenario.rs,
``robot_defaults``).

Run: ``exorehab perf convergence`` (docs/performance.md shows its table and
plot). Printed numbers only; nothing here is asserted on timing.
"""

from __future__ import annotations

import copy
import csv
import datetime
import pathlib
import time

import numpy as np

from exorehab.bench import pool
from exorehab.bench.run import execute, plan
from exorehab.bench.spec import Suite, population

#: The reference plant rate (Hz): every other rate is compared with it.
REFERENCE_HZ = 50000.0
#: The second-best integration: its difference from the reference is the floor.
FLOOR_HZ = 20000.0
#: A rate is converged within this factor of the floor's errors ...
FLOOR_FACTOR = 2.0
#: ... or within this relative error (the tolerance the suite's results are
#: held to when the plant changes, issue 19): a floor of 0.01 % does not make
#: 0.05 % an error worth paying for.
ABS_TOLERANCE = 0.01
#: Plant rates tried per robot (Hz; each a multiple of the robot's control rate).
RATES = {
    "ets_marse": (2000.0, 4000.0, 10000.0, FLOOR_HZ, REFERENCE_HZ),
    "nuaa7": (500.0, 1000.0, 2000.0, 5000.0, FLOOR_HZ, REFERENCE_HZ),
    "pam4": (200.0, 500.0, 1000.0, 2000.0, FLOOR_HZ, REFERENCE_HZ),
}
#: The metrics compared (joint "all").
METRICS = ("rms_error", "rms_torque")
#: The stress runs' length (s): every built-in law at its default gains on a
#: small sinusoid about home + 0.3 rad (tests/test_controllers.py's), many of
#: them far from tuned for the robot, driving joints into their end stops.
STRESS_DURATION_S = 1.0


def study_runs(suite: Suite, subjects: int = 4, robots: tuple[str, ...] | None = None) -> list[dict]:
    """The suite's runs of the study: default scenario, document tasks, the
    first ``subjects`` patients, every controller."""
    names = {p.name for p in population(suite.population, suite.seed)[:subjects]}
    runs = []
    for r in plan(suite):
        robot, task, subject, scenario, _ = r["key"]
        if scenario != "default" or r["task"].get("held_out") or (robots and robot not in robots):
            continue
        if subject in names:
            runs.append(r)
    return runs


def stress_failures(robot_name: str, rate: float) -> list[str]:
    """The stress runs that diverge (the plant state not finite) with the
    plant at ``rate``: every built-in law at its default gains, and the
    stiffest admissible subject. The suite's runs do not reach every stiff
    state a user's run can (NUAA-7 at 500 Hz under six laws, at 1 kHz with
    the subject at its bounds)."""
    import exorehab as ex

    r = ex.robots.by_name(robot_name)
    off = np.clip(ex.robots.home(r) + 0.3, np.asarray(r.lower) + 0.1, np.asarray(r.upper) - 0.1)
    task = ex.tasks.Sinusoid(r, amplitude_rad=0.08, frequency_hz=0.5, offset_rad=off, duration_s=STRESS_DURATION_S)
    failed = []
    for name in ex.controllers.SPECS:
        try:
            ex.simulate(r, ex.controllers.by_name(name), task, scenario={"plant_rate_hz": rate})
        except ValueError as e:
            if "not finite" in str(e):
                failed.append(name)  # otherwise the law refuses the task (a Cartesian law, a camera law)
    # The subject at every viscous and stiffness bound at once (tests/test_user_errors.py's):
    # the stiffest wearer a scenario admits.
    person = ex.subjects.stiffest(r)
    try:
        ex.simulate(r, ex.controllers.PDGravity(), task, subject=person, scenario={"plant_rate_hz": rate})
    except ValueError as e:
        if "not finite" in str(e):
            failed.append("PDGravity with the subject at its bounds")
    return failed


def _timed(item: tuple[float, dict]) -> tuple[tuple, float, dict, str, float]:
    rate, run = item
    start = time.perf_counter()
    key, rows, err = execute(run)
    wall = time.perf_counter() - start
    values = {m: v for j, m, v in rows if j == "all" and m in (*METRICS, "failed", "unstable")}
    return key, rate, values, err, wall


def run_study(runs: list[dict], workers: int = 2, rates=None, progress=None) -> list[dict]:
    """Every run at every rate of its robot; one row per (run, rate)."""
    items = []
    for r in runs:
        for rate in (rates or RATES)[r["robot"]]:
            rr = copy.deepcopy(r)
            rr["scenario"]["plant_rate_hz"] = rate
            items.append((rate, rr))
    out: list[dict] = []

    def done(res):
        key, rate, values, err, wall = res
        out.append({"key": key, "rate": rate, "wall_s": wall, "error": err, **values})
        if progress:
            progress(len(out), len(items))

    def failed(item, why):
        rate, run = item
        out.append({"key": run["key"], "rate": rate, "wall_s": float("nan"), "error": why, "failed": 1.0})

    pool.run_all(_timed, items, workers, None, done, failed)
    out.sort(key=lambda row: (row["key"], row["rate"]))
    return out


def summarise(rows: list[dict]) -> list[dict]:
    """Per robot and rate: mean wall time per run, median and 90th-percentile
    relative error of each metric against the reference, failures the
    reference does not have."""
    ref = {row["key"]: row for row in rows if row["rate"] == REFERENCE_HZ}
    table = []
    for robot in sorted({row["key"][0] for row in rows}):
        for rate in sorted({row["rate"] for row in rows if row["key"][0] == robot}):
            sel = [row for row in rows if row["key"][0] == robot and row["rate"] == rate]
            entry = {"robot": robot, "rate_hz": rate, "runs": len(sel)}
            entry["ms_per_run"] = 1e3 * float(np.nanmean([row["wall_s"] for row in sel]))
            new_failures = 0
            for m in METRICS:
                errs = []
                for row in sel:
                    base = ref.get(row["key"])
                    if base is None or base.get("failed") or base.get("unstable"):
                        continue  # the reference itself failed or diverged: nothing to converge to
                    if row.get("failed") or row.get("unstable"):
                        new_failures += m == METRICS[0]
                        continue
                    if base.get(m, 0.0) > 0.0:
                        errs.append(abs(row[m] - base[m]) / base[m])
                entry[f"{m}_p50"] = float(np.median(errs)) if errs else float("nan")
                entry[f"{m}_p90"] = float(np.percentile(errs, 90)) if errs else float("nan")
            entry["new_failures"] = new_failures
            entry["stress_failures"] = ""
            table.append(entry)
    return table


def add_stress(table: list[dict]) -> None:
    """Each row's stress failures (below the floor's rate; the names, ``;``-joined)."""
    for e in table:
        if e["rate_hz"] < FLOOR_HZ:
            e["stress_failures"] = ";".join(stress_failures(e["robot"], e["rate_hz"]))


def converged_rate(table: list[dict], robot: str) -> float | None:
    """The robot's lowest rate whose median and 90th-percentile errors are
    within FLOOR_FACTOR × the floor's (or ABS_TOLERANCE), that fails no more
    runs the reference does not than the floor does, and whose stress runs
    all stay finite. The errors need not fall monotonically with the
    rate: they are mostly the closed loops' sensitivity, which the floor measures."""
    rows = {e["rate_hz"]: e for e in table if e["robot"] == robot}
    floor = rows.get(FLOOR_HZ)
    if floor is None:
        return None
    for rate in sorted(rows):
        e = rows[rate]
        # Runs flagged unstable at this rate and not at the reference: no more than at the floor
        # (the flag itself flips with the loop's sensitivity: the floor has some on PAM-4).
        ok = (
            e["new_failures"] <= floor["new_failures"]
            and not e.get("stress_failures")
            and all(
                e[f"{m}_{q}"] <= max(FLOOR_FACTOR * floor[f"{m}_{q}"], ABS_TOLERANCE)
                for m in METRICS
                for q in ("p50", "p90")
            )
        )
        if ok or rate >= FLOOR_HZ:
            return rate
    return None


def write(
    rows: list[dict], table: list[dict], out: pathlib.Path, machine: str, command: str
) -> dict[str, pathlib.Path]:
    """runs.csv, summary.csv, convergence.png and convergence.md in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["robot", "task", "subject", "scenario", "controller", "rate_hz", "wall_s", *METRICS, "failed", "error"]
        )
        for row in rows:
            w.writerow(
                [
                    *row["key"],
                    row["rate"],
                    row["wall_s"],
                    *(row.get(m, "") for m in METRICS),
                    row.get("failed", 0.0),
                    row["error"],
                ]
            )
    with open(out / "summary.csv", "w", newline="") as f:
        summary = csv.DictWriter(f, fieldnames=list(table[0]))
        summary.writeheader()
        summary.writerows(table)
    robots = sorted({e["robot"] for e in table})
    fig, axes = plt.subplots(1, len(robots), figsize=(4.6 * len(robots), 3.8), squeeze=False)
    for ax, robot in zip(axes[0], robots, strict=True):
        rows_r = [e for e in table if e["robot"] == robot and e["rate_hz"] != REFERENCE_HZ]
        cost = [e["ms_per_run"] for e in rows_r]
        for m, style in zip(METRICS, ("o-", "s--"), strict=True):
            ax.loglog(cost, [max(e[f"{m}_p50"], 1e-6) for e in rows_r], style, label=f"{m} median")
            ax.loglog(cost, [max(e[f"{m}_p90"], 1e-6) for e in rows_r], style, alpha=0.4, label=f"{m} p90")
        for e in rows_r:
            ax.annotate(f"{e['rate_hz'] / 1000:g} kHz", (e["ms_per_run"], max(e["rms_error_p50"], 1e-6)), fontsize=7)
        chosen = converged_rate(table, robot)
        ax.set_title(f"{robot}: converged from {chosen / 1000:g} kHz" if chosen else robot, fontsize=9)
        ax.set_xlabel("ms per trial")
        ax.set_ylabel(f"relative error vs {REFERENCE_HZ / 1000:g} kHz RK4")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"Plant rate: metric error against cost ({machine})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "convergence.png", dpi=110)
    plt.close(fig)
    (out / "convergence.md").write_text(markdown(table, machine, command))
    return {
        "runs": out / "runs.csv",
        "summary": out / "summary.csv",
        "plot": out / "convergence.png",
        "markdown": out / "convergence.md",
    }


def markdown(table: list[dict], machine: str, command: str) -> str:
    """The summary as a Markdown table, with its command, date and machine."""
    day = datetime.date.today().isoformat()
    lines = [
        f"Generated by `{command}` on {day}, {machine}.",
        "",
        "| robot | plant rate | ms / trial | rms_error p50 / p90 | rms_torque p50 / p90 | new failures "
        "| stress runs diverging | |",
        "|---|---:|---:|---:|---:|---:|---|---|",
    ]
    for e in table:
        tag = ""
        if e["rate_hz"] == REFERENCE_HZ:
            tag = "reference"
        elif e["rate_hz"] == FLOOR_HZ:
            tag = "floor"
        if converged_rate(table, e["robot"]) == e["rate_hz"]:
            tag = (tag + ", " if tag else "") + "lowest converged"
        ref = e["rate_hz"] == REFERENCE_HZ

        def pct(v, ref=ref):
            return "–" if ref else f"{100 * v:.2f} %"

        lines.append(
            f"| {e['robot']} | {e['rate_hz'] / 1000:g} kHz | {e['ms_per_run']:.0f} | "
            f"{pct(e['rms_error_p50'])} / {pct(e['rms_error_p90'])} | "
            f"{pct(e['rms_torque_p50'])} / {pct(e['rms_torque_p90'])} | {e['new_failures']} | "
            f"{e.get('stress_failures', '').replace(';', ', ') or '–'} | {tag} |"
        )
    return "\n".join(lines) + "\n"
