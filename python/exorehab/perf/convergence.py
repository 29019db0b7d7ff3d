"""The plant integrator's convergence study: what each robot's plant rate
and integration scheme cost and what they change in the trials' metrics.

Every run of the default suite's default scenario on the robot's document
tasks (every controller, the first ``subjects`` patients; the suite's seeds)
is run with the plant at several (rate, scheme) configurations
(:data:`CONFIGS`: RK4 at several rates, Ralston's three-stage RK3, the
two-stage midpoint rule and one-stage semi-implicit Euler at some), and each
run's metrics are compared with the same run with RK4 at
:data:`REFERENCE_HZ` (50 kHz). The closed loops are sensitive: quantised
sensors, noise and saturation make two accurate integrations of one run part
by more than their truncation error. That spread is measured, not assumed:
RK4 at :data:`FLOOR_HZ` (20 kHz) against the reference is the *floor*, the
difference no plant configuration can remove. A configuration is
*converged* when its median and 90th-percentile relative errors are within
:data:`FLOOR_FACTOR` × the floor's (or within :data:`ABS_TOLERANCE`), it
fails no more runs the reference does not than the floor does, no stress
run diverges and a perturbation of the plant is not amplified beyond the
floor's (:func:`sensitivity`, :func:`amplification`; all in
:func:`converged_plant`); each robot's default is its
cheapest converged configuration, by dynamics evaluations per simulated
second (rate × stages), unless docs/performance.md "Plant rate" states
otherwise (crates/core/src/world/scenario.rs, ``robot_defaults``).

Run: ``exorehab perf convergence`` (docs/performance.md shows its table and
plot). Printed numbers only; nothing here is asserted on timing.
"""

from __future__ import annotations

import copy
import csv
import datetime
import json
import pathlib
import time

import numpy as np

from exorehab import _core, calibration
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
#: Stages per step of each scheme (the core's ``Integrator``).
STAGES = _core.plant_integrators()
#: Plant configurations tried per robot: (rate Hz, scheme), each rate a
#: multiple of the robot's control rate; the floor and the reference are RK4.
CONFIGS = {
    "ets_marse": (
        (2000.0, "midpoint"),
        (4000.0, "midpoint"),
        (2000.0, "semi_implicit_euler"),
        (4000.0, "semi_implicit_euler"),
        (2000.0, "rk3"),
        (2000.0, "rk4"),
        (4000.0, "rk4"),
        (10000.0, "rk4"),
        (FLOOR_HZ, "rk4"),
        (REFERENCE_HZ, "rk4"),
    ),
    "nuaa7": (
        (1000.0, "midpoint"),
        (2000.0, "midpoint"),
        (2000.0, "semi_implicit_euler"),
        (5000.0, "semi_implicit_euler"),
        (1000.0, "rk3"),
        (2000.0, "rk3"),
        (500.0, "rk4"),
        (1000.0, "rk4"),
        (2000.0, "rk4"),
        (5000.0, "rk4"),
        (FLOOR_HZ, "rk4"),
        (REFERENCE_HZ, "rk4"),
    ),
    "pam4": (
        (500.0, "midpoint"),
        (1000.0, "midpoint"),
        (1000.0, "semi_implicit_euler"),
        (2000.0, "semi_implicit_euler"),
        (500.0, "rk3"),
        (1000.0, "rk3"),
        (200.0, "rk4"),
        (500.0, "rk4"),
        (1000.0, "rk4"),
        (2000.0, "rk4"),
        (FLOOR_HZ, "rk4"),
        (REFERENCE_HZ, "rk4"),
    ),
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


def stress_failures(robot_name: str, rate: float, integrator: str = "rk4") -> list[str]:
    """The stress runs that diverge (the plant state not finite) with the
    plant at ``rate`` with ``integrator``: every built-in law at its default gains, the
    stiffest admissible subject, and the stiffest plant the robot's
    calibration admits (``calibration.stiffest_plant``). The suite's runs do not reach every stiff
    state a user's run can (NUAA-7 at 500 Hz under six laws, at 1 kHz with
    the subject at its bounds)."""
    import exorehab as ex

    r = ex.robots.by_name(robot_name)
    task = _stress_task(r)
    plant = {"plant_rate_hz": rate, "plant_integrator": integrator}
    failed = []
    for name in ex.controllers.SPECS:
        try:
            ex.simulate(r, ex.controllers.by_name(name), task, scenario=plant)
        except ValueError as e:
            if "not finite" in str(e):
                failed.append(name)  # otherwise the law refuses the task (a Cartesian law, a camera law)
    # The subject at every viscous and stiffness bound at once (tests/test_user_errors.py's):
    # the stiffest wearer a scenario admits.
    person = ex.subjects.stiffest(r)
    try:
        ex.simulate(r, ex.controllers.PDGravity(), task, subject=person, scenario=plant)
    except ValueError as e:
        if "not finite" in str(e):
            failed.append("PDGravity with the subject at its bounds")
    # The stiffest plant the robot's calibration admits (its springs at their stiffest bounds): a
    # recalibration may land there, and the midpoint rule, unstable on the imaginary axis, cannot
    # carry a lightly damped spring mode RK4 can (ETS-MARSE's compliant harmonic drives at 3×).
    stiff = calibration.stiffest_plant(robot_name)
    if stiff:
        try:
            ex.simulate(r, ex.controllers.PDGravity(), task, scenario={**plant, "plant": stiff})
        except ValueError as e:
            if "not finite" in str(e):
                failed.append("PDGravity on the stiffest calibrated plant")
    return failed


#: The payload (kg) that perturbs the sensitivity runs: a change of the plant
#: far below any physical one, so what it moves is the integration's own
#: amplification of a perturbation.
SENSITIVITY_PAYLOAD_KG = 1e-9
#: A law's run may move by at most this factor more than at the floor ...
SENSITIVITY_FACTOR = 100.0
#: ... or by at most this much (rad): a tenth of the smallest position count
#: of the three robots' sensors (ETS-MARSE's Hall count on joints 1–2,
#: 0.73 mrad), which no metric resolves. (NUAA-7 under NABSMC, 1 s: the
#: floor 3·10⁻⁸ rad, RK4 at 2 kHz 4·10⁻⁸, the midpoint rule at 2 kHz 6.5·10⁻³.)
SENSITIVITY_ABS_RAD = 1e-4


def _stress_task(r):
    import exorehab as ex

    off = np.clip(ex.robots.home(r) + 0.3, np.asarray(r.lower) + 0.1, np.asarray(r.upper) - 0.1)
    return ex.tasks.Sinusoid(r, amplitude_rad=0.08, frequency_hz=0.5, offset_rad=off, duration_s=STRESS_DURATION_S)


def sensitivity(robot_name: str, rate: float, integrator: str = "rk4") -> dict[str, float]:
    """Per built-in law, how far (rad, the largest over joints and samples) its
    stress run moves when the plant carries SENSITIVITY_PAYLOAD_KG more, ideal
    sensors (a quantised reading would turn any difference into a whole
    count). A stable closed loop keeps it of the perturbation's order and a
    chaotic one (a law far from tuned, bouncing off its stops) makes it large
    whatever the scheme: so each law is judged against itself at the floor
    (:func:`amplification`). A scheme with a weakly unstable mode (the
    midpoint rule has no stability on the imaginary axis) amplifies it by
    orders of magnitude more, while the suite's metrics, inside the loops'
    noise, may not show it."""
    import exorehab as ex

    r = ex.robots.by_name(robot_name)
    task = _stress_task(r)
    plant = {"plant_rate_hz": rate, "plant_integrator": integrator, "sensors": "ideal"}
    out = {}
    for name in ex.controllers.SPECS:
        try:
            a = ex.simulate(r, ex.controllers.by_name(name), task, scenario=plant)
            b = ex.simulate(
                r, ex.controllers.by_name(name), task, scenario={**plant, "payload_kg": SENSITIVITY_PAYLOAD_KG}
            )
        except ValueError:
            continue  # diverging (a stress failure) or refusing the task (a Cartesian law)
        out[name] = float(np.max(np.abs(a.q - b.q)))
    return out


def amplification(entry: dict, floor: dict) -> tuple[float, str]:
    """The largest ratio, over the laws both ran, of the entry's sensitivity
    to what it may be (SENSITIVITY_FACTOR × the floor's, at least
    SENSITIVITY_ABS_RAD), and that law ((0.0, '') when not measured): above 1
    the configuration amplifies a perturbation the floor does not."""
    mine, base = entry.get("sensitivity") or {}, floor.get("sensitivity") or {}
    ratios = [(mine[k] / max(SENSITIVITY_FACTOR * base[k], SENSITIVITY_ABS_RAD), k) for k in mine if k in base]
    return max(ratios, default=(0.0, ""))


def _timed(item: tuple[tuple[float, str], dict]) -> tuple[tuple, tuple[float, str], dict, str, float]:
    config, run = item
    start = time.perf_counter()
    key, rows, err = execute(run)
    wall = time.perf_counter() - start
    values = {m: v for j, m, v in rows if j == "all" and m in (*METRICS, "failed", "unstable")}
    return key, config, values, err, wall


def run_study(runs: list[dict], workers: int = 2, configs=None, progress=None, plant=None) -> list[dict]:
    """Every run at every (rate, scheme) of its robot; one row per (run,
    configuration). ``plant``: plant parameters set in every run (a model
    change's effect, tools/friction_smoothing_change.py)."""
    items = []
    for r in runs:
        for rate, integrator in (configs or CONFIGS)[r["robot"]]:
            rr = copy.deepcopy(r)
            rr["scenario"]["plant_rate_hz"] = rate
            rr["scenario"]["plant_integrator"] = integrator
            if plant:
                rr["scenario"]["plant"] = {**rr["scenario"].get("plant", {}), **plant}
            items.append(((rate, integrator), rr))
    out: list[dict] = []

    def row(key, config, wall, err, values):
        return {"key": key, "rate": config[0], "integrator": config[1], "wall_s": wall, "error": err, **values}

    def done(res):
        key, config, values, err, wall = res
        out.append(row(key, config, wall, err, values))
        if progress:
            progress(len(out), len(items))

    def failed(item, why):
        config, run = item
        out.append(row(run["key"], config, float("nan"), why, {"failed": 1.0}))

    pool.run_all(_timed, items, workers, None, done, failed)
    out.sort(key=lambda r: (r["key"], r["rate"], r["integrator"]))
    return out


def _config(row: dict) -> tuple[float, str]:
    return row["rate"], row.get("integrator", "rk4")


def _cost(entry: dict) -> tuple[float, float]:
    """Dynamics evaluations per simulated second, then the rate (ties)."""
    return entry["rate_hz"] * STAGES[entry["integrator"]], entry["rate_hz"]


def summarise(rows: list[dict]) -> list[dict]:
    """Per robot and configuration: mean wall time per run, median and
    90th-percentile relative error of each metric against the reference,
    failures the reference does not have."""
    ref = {row["key"]: row for row in rows if _config(row) == (REFERENCE_HZ, "rk4")}
    table = []
    for robot in sorted({row["key"][0] for row in rows}):
        configs = {_config(row) for row in rows if row["key"][0] == robot}
        for rate, integrator in sorted(configs, key=lambda c: (c[1] != "rk4", c[0])):
            sel = [row for row in rows if row["key"][0] == robot and _config(row) == (rate, integrator)]
            entry = {"robot": robot, "rate_hz": rate, "integrator": integrator, "runs": len(sel)}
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


def _is(entry: dict, rate: float) -> bool:
    return entry["rate_hz"] == rate and entry["integrator"] == "rk4"


def add_stress(table: list[dict]) -> None:
    """Each row's stress failures (below the floor; the names, ``;``-joined)
    and, the floor's included, its :func:`sensitivity`."""
    for e in table:
        if _cost(e) < _cost({"rate_hz": FLOOR_HZ, "integrator": "rk4"}):
            e["stress_failures"] = ";".join(stress_failures(e["robot"], e["rate_hz"], e["integrator"]))
        if _cost(e) <= _cost({"rate_hz": FLOOR_HZ, "integrator": "rk4"}):
            e["sensitivity"] = sensitivity(e["robot"], e["rate_hz"], e["integrator"])


def converged_plant(table: list[dict], robot: str) -> tuple[float, str] | None:
    """The robot's cheapest (rate, scheme) by dynamics evaluations per
    simulated second whose median and 90th-percentile errors are within
    FLOOR_FACTOR × the floor's (or ABS_TOLERANCE), that fails no more runs
    the reference does not than the floor does, whose stress runs all stay
    finite and that amplifies no law's perturbation beyond what
    :func:`amplification` allows; the floor itself if nothing cheaper is. The errors need not
    fall monotonically with the rate: they are mostly the closed loops'
    sensitivity, which the floor measures."""
    rows = [e for e in table if e["robot"] == robot]
    floor = next((e for e in rows if _is(e, FLOOR_HZ)), None)
    if floor is None:
        return None
    for e in sorted(rows, key=_cost):
        # Runs flagged unstable here and not at the reference: no more than at the floor
        # (the flag itself flips with the loop's sensitivity: the floor has some on PAM-4).
        ok = (
            e["new_failures"] <= floor["new_failures"]
            and not e.get("stress_failures")
            and amplification(e, floor)[0] <= 1.0
            and all(
                e[f"{m}_{q}"] <= max(FLOOR_FACTOR * floor[f"{m}_{q}"], ABS_TOLERANCE)
                for m in METRICS
                for q in ("p50", "p90")
            )
        )
        if ok or e is floor:
            return e["rate_hz"], e["integrator"]
    return None


def _times(entry: dict, table: list[dict]) -> str:
    """The entry's amplification (≤ 1 passes) and its law ('–' where not measured)."""
    floor = next((e for e in table if e["robot"] == entry["robot"] and _is(e, FLOOR_HZ)), {})
    if not entry.get("sensitivity") or not floor.get("sensitivity") or _is(entry, FLOOR_HZ):
        return "–"
    ratio, law = amplification(entry, floor)
    return f"{ratio:.2g} ({law})"


def label(rate: float, integrator: str) -> str:
    """'2 kHz RK4', '2 kHz RK3', '1 kHz midpoint', '2 kHz semi-implicit Euler'."""
    name = {"semi_implicit_euler": "semi-implicit Euler"}.get(integrator, integrator)
    return f"{rate / 1000:g} kHz {name.upper() if name.startswith('rk') else name}"


#: Plot colour and marker per scheme.
_STYLES = {
    "rk4": ("tab:blue", "o"),
    "rk3": ("tab:green", "D"),
    "midpoint": ("tab:orange", "^"),
    "semi_implicit_euler": ("tab:red", "*"),
}


def write(
    rows: list[dict], table: list[dict], out: pathlib.Path, machine: str, command: str
) -> dict[str, pathlib.Path]:
    """runs.csv, summary.csv, convergence.png and convergence.md in ``out``."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "robot",
                "task",
                "subject",
                "scenario",
                "controller",
                "rate_hz",
                "integrator",
                "wall_s",
                *METRICS,
                "failed",
                "error",
            ]
        )
        for row in rows:
            w.writerow(
                [
                    *row["key"],
                    row["rate"],
                    row.get("integrator", "rk4"),
                    row["wall_s"],
                    *(row.get(m, "") for m in METRICS),
                    row.get("failed", 0.0),
                    row["error"],
                ]
            )
    with open(out / "summary.csv", "w", newline="") as f:
        fields = list(dict.fromkeys(k for e in table for k in e))
        summary = csv.DictWriter(f, fieldnames=fields)
        summary.writeheader()
        summary.writerows({k: json.dumps(v) if isinstance(v, dict) else v for k, v in e.items()} for e in table)
    robots = sorted({e["robot"] for e in table})
    # One row per metric, one column per robot; per scheme one colour and
    # marker, the median solid and the 90th percentile faded.
    fig, axes = plt.subplots(len(METRICS), len(robots), figsize=(4.6 * len(robots), 3.3 * len(METRICS)), squeeze=False)
    for col, robot in enumerate(robots):
        for integrator in STAGES:
            colour, marker = _STYLES.get(integrator, ("black", "x"))
            rows_r = sorted(
                (
                    e
                    for e in table
                    if e["robot"] == robot and e["integrator"] == integrator and not _is(e, REFERENCE_HZ)
                ),
                key=_cost,
            )
            if not rows_r:
                continue
            cost = [e["ms_per_run"] for e in rows_r]
            for panel, m in enumerate(METRICS):
                ax = axes[panel][col]
                name = label(1000.0, integrator).removeprefix("1 kHz ")
                for stat, line, alpha, what in (("p50", "-", 1.0, "median"), ("p90", "--", 0.35, "90th percentile")):
                    ax.loglog(
                        cost,
                        [max(e[f"{m}_{stat}"], 1e-6) for e in rows_r],
                        line,
                        marker=marker,
                        color=colour,
                        alpha=alpha,
                        label=f"{name}, {what}",
                    )
                for k, e in enumerate(rows_r):
                    ax.annotate(
                        f"{e['rate_hz'] / 1000:g}",
                        (e["ms_per_run"], max(e[f"{m}_p50"], 1e-6)),
                        fontsize=6,
                        color=colour,
                        xytext=(2, 5 if k % 2 else -8),
                        textcoords="offset points",
                    )
        chosen = converged_plant(table, robot)
        axes[0][col].set_title(f"{robot}: cheapest converged {label(*chosen)}" if chosen else robot, fontsize=9)
        for panel, m in enumerate(METRICS):
            ax = axes[panel][col]
            ax.set_xlabel("ms per trial (labels: plant rate, kHz)")
            ax.set_ylabel(f"{m}: relative error vs {REFERENCE_HZ / 1000:g} kHz RK4", fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
            # Plain tick labels: the log axis's minor labels overlap over a decade this narrow.
            ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    axes[0][0].legend(fontsize=6)
    fig.suptitle(f"Plant rate and scheme: metric error against cost ({machine})", fontsize=9)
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
        "| robot | plant | ms / trial | rms_error p50 / p90 | rms_torque p50 / p90 | new failures "
        "| stress runs diverging | perturbation growth | |",
        "|---|---|---:|---:|---:|---:|---|---:|---|",
    ]
    for e in table:
        tag = ""
        if _is(e, REFERENCE_HZ):
            tag = "reference"
        elif _is(e, FLOOR_HZ):
            tag = "floor"
        if converged_plant(table, e["robot"]) == (e["rate_hz"], e["integrator"]):
            tag = (tag + ", " if tag else "") + "cheapest converged"
        ref = _is(e, REFERENCE_HZ)

        def pct(v, ref=ref):
            return "–" if ref else f"{100 * v:.2f} %"

        lines.append(
            f"| {e['robot']} | {label(e['rate_hz'], e['integrator'])} | {e['ms_per_run']:.0f} | "
            f"{pct(e['rms_error_p50'])} / {pct(e['rms_error_p90'])} | "
            f"{pct(e['rms_torque_p50'])} / {pct(e['rms_torque_p90'])} | {e['new_failures']} | "
            f"{e.get('stress_failures', '').replace(';', ', ') or '–'} | {_times(e, table)} | {tag} |"
        )
    return "\n".join(lines) + "\n"
