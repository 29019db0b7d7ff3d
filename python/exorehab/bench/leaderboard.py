"""The leaderboard: per scenario × task, controllers ranked by the task's own
tracking error over the population (median, p95, failures), a per-robot
summary, leaderboard.md and report.html with box plots.
"""

from __future__ import annotations

import csv
import math
import pathlib
from typing import NamedTuple

import numpy as np

from exorehab import experiments
from exorehab.bench.spec import Suite, SuiteTask
from exorehab.bench.store import write_atomic

RANKED_BY = {
    "rms_error": ("‖e‖_RMS", "rad"),
    "rms_cartesian_error_m": ("‖e_x‖_RMS", "m"),
    "intention_error_m": ("intention error", "m"),
}


def ranking_metric(spec: experiments.TaskSpec) -> str:
    """The tracking error a task ranks controllers by (and tuning minimises):
    the handle's distance to the patient's intended path for an active task,
    the handle's true Cartesian error for a Cartesian path (so joint-space and
    visual laws are judged alike), the joint error norm otherwise."""
    if spec.patient is not None:
        return "intention_error_m"
    return "rms_cartesian_error_m" if spec.cartesian else "rms_error"


def _task_specs(suite: Suite) -> dict[tuple[str, str], SuiteTask]:
    return {(e.robot, t.name): t for e in suite.entries for t in e.tasks}


def _read(results_path) -> dict[tuple, dict[str, dict[str, list[float]]]]:
    """(robot, scenario, task) → controller → metric → values over the runs
    (the "all" rows, and chattering over the task's joints)."""
    by: dict[tuple, dict[str, dict[str, list[float]]]] = {}
    with open(results_path, newline="") as f:
        for r in csv.DictReader(f):
            if r["joint"] != "all" and r["metric"] != "chattering":
                continue
            cell = by.setdefault((r["robot"], r["scenario"], r["task"]), {}).setdefault(r["controller"], {})
            cell.setdefault(r["metric"], []).append(float(r["value"]))
    return by


def patients_line(suite: Suite, results_path) -> str:
    """What the results hold: how many of the population's patients (a quick run has a few)."""
    with open(results_path, newline="") as f:
        seen = {r["subject"] for r in csv.DictReader(f)}
    size = suite.population.size
    share = "all" if len(seen) >= size else f"{len(seen)}"
    return f"Seed {suite.seed}; {share} of the population's {size} patients in these results (one run each per cell)."


def _title(robot: str, scenario: str, task: str, spec: SuiteTask | None) -> str:
    where = f" ({scenario})" if scenario != "default" else ""
    return f"{robot}{where} — {task}" + (" (held out)" if spec is not None and spec.held_out else "")


def controller_colours(names: list[str]) -> dict[str, tuple]:
    """One colour per controller name, the same in every figure of a report."""
    from matplotlib import colormaps

    cmap = colormaps["tab20"]
    return {name: cmap(k % cmap.N) for k, name in enumerate(names)}


def html_report(suite: Suite, results_path, path) -> None:
    """report.html (the template ``bench/templates/report.html``): the
    leaderboard tables and, per robot, scenario and task, the distribution of
    the ranked tracking error and of ‖τ‖_RMS over the population per
    controller (box plots, images embedded)."""
    import base64
    import io

    import jinja2
    from matplotlib.figure import Figure

    specs = _task_specs(suite)
    results = _read(results_path)
    colours = controller_colours(sorted({k for ctls in results.values() for k in ctls}))
    figures = []
    for (robot, scenario, task), ctls in sorted(results.items()):
        spec = specs.get((robot, task))
        ranked = ranking_metric(spec) if spec is not None else "rms_error"
        label, unit = RANKED_BY[ranked]
        # One order for both panels (the ranking's: best on top), one colour per controller
        # across every figure, names on the vertical axis where they have room, log axes.
        ranked_data = {k: v[ranked] for k, v in ctls.items() if v.get(ranked)}
        order = sorted(ranked_data, key=lambda k: np.median(ranked_data[k]), reverse=True)
        fig = Figure(figsize=(11, 1.2 + 0.26 * max(len(order), 2)))
        axes = fig.subplots(1, 2, sharey=True)
        for ax, (metric, xlabel) in zip(
            axes, ((ranked, f"{label} ({unit})"), ("rms_torque", "‖τ‖_RMS (N·m)")), strict=True
        ):
            data = [np.asarray(ctls[k].get(metric) or [np.nan], float) for k in order]
            box = ax.boxplot(data, orientation="horizontal", tick_labels=order, patch_artist=True, widths=0.6)
            for patch, k in zip(box["boxes"], order, strict=True):
                patch.set_facecolor(colours[k])
            finite = np.concatenate([d[np.isfinite(d)] for d in data]) if data else np.array([])
            if finite.size and finite.min() > 0:
                ax.set_xscale("log")
            ax.set_xlabel(xlabel)
            ax.tick_params(axis="y", labelsize=8)
            ax.grid(alpha=0.3, which="both", axis="x")
        title = _title(robot, scenario, task, spec)
        fig.suptitle(title)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)
        figures.append({"title": title, "png": base64.b64encode(buf.getvalue()).decode()})
    found = tables(suite, results_path)
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("exorehab.bench", "templates"), autoescape=True, undefined=jinja2.StrictUndefined
    )
    text = env.get_template("report.html").render(
        suite=suite.name,
        plants=plants(suite),
        patients=patients_line(suite, results_path),
        figures=figures,
        tables=[*summary(found), *found],
    )
    write_atomic(pathlib.Path(path), text)


class Table(NamedTuple):
    robot: str
    title: str
    header: list[str]
    rows: list[list[str]]


def tables(suite: Suite, results_path) -> list[Table]:
    """The leaderboard's tables: per robot, scenario and task, a title, the
    header and the rows of controllers ranked by median tracking error over
    the population (failed runs last)."""
    specs = _task_specs(suite)

    def med(c, m):
        v = c.get(m, [])
        return float(np.median(v)) if v else math.nan

    tables = []
    for (robot, scenario, task), ctls in sorted(_read(results_path).items()):
        spec = specs.get((robot, task))
        ranked = ranking_metric(spec) if spec is not None else "rms_error"
        label, unit = RANKED_BY[ranked]
        order = sorted(ctls.items(), key=lambda kv: (math.isnan(med(kv[1], ranked)), med(kv[1], ranked)))
        body = []
        for rank, (name, c) in enumerate(order, 1):
            e = c.get(ranked, [])
            p95 = float(np.percentile(e, 95)) if e else math.nan
            runs = len(c.get("failed", []))
            failed, unstable = int(sum(c.get("failed", []))), int(sum(c.get("unstable", [])))
            limit = sum(1 for v in c.get("limit_violation_s", []) if v > 0)
            body.append(
                [
                    str(rank),
                    name,
                    f"{med(c, ranked):.4g}",
                    f"{p95:.4g}",
                    f"{med(c, 'rms_torque'):.4g}",
                    f"{med(c, 'chattering'):.4g}",
                    f"{med(c, 'saturation_time_s'):.3g}",
                    f"{failed} / {unstable} / {limit} / {runs}",
                ]
            )
        header = [
            "rank",
            "controller",
            f"{label} median ({unit})",
            "p95",
            "‖τ‖_RMS median (N·m)",
            "chattering median",
            "saturation (s)",
            "failed / unstable / limit hits / runs",
        ]
        tables.append(Table(robot, _title(robot, scenario, task, spec), header, body))
    return tables


def summary(tables_: list[Table]) -> list[Table]:
    """Per robot, controllers by their mean rank over the robot's tables
    (scenario × task) that each ran in, with how many tables each ran and
    won. A mean over one table and a mean over five are not comparable, so
    the controllers that ran in every table come first, by mean rank, and
    those that ran in fewer after them, by mean rank too."""
    out = []
    for robot in dict.fromkeys(t.robot for t in tables_):
        ranks: dict[str, list[int]] = {}
        total = 0
        for t in tables_:
            if t.robot == robot:
                total += 1
                for row in t.rows:
                    ranks.setdefault(row[1], []).append(int(row[0]))
        order = sorted(ranks.items(), key=lambda kv: (len(kv[1]) < total, np.mean(kv[1]), kv[0]))
        rows = [[name, f"{np.mean(r):.2f}", str(r.count(1)), f"{len(r)} of {total}"] for name, r in order]
        title = (
            f"{robot}: overall (mean rank over the tables each controller ran in; "
            f"those in fewer than all {total} follow the others)"
        )
        out.append(Table(robot, title, ["controller", "mean rank", "wins", "tables"], rows))
    return out


def plants(suite: Suite) -> list[str]:
    """Which plant each robot entry's scenarios ran on: calibrated (with the
    calibration file's date and command) or as published."""
    from exorehab import calibration as C
    from exorehab.scenario import Scenario

    out = []
    for e in suite.entries:
        for name, scen in e.named_scenarios.items():
            if Scenario.load(scen).calibration == "calibrated":
                fit = C.load(e.robot).fit
                out.append(
                    f"{e.robot}/{name}: calibrated plant ({C.path_of(e.robot).name}, `{fit.command}`, {fit.date})"
                )
            else:
                out.append(f"{e.robot}/{name}: the plant as published (the robot's ASSUMED defaults, no calibration)")
    return out


def leaderboard(suite: Suite, results_path) -> str:
    """Per robot, scenario and task, controllers ranked by median tracking
    error over the population, after a per-robot summary (Markdown)."""
    lines = [f"# Leaderboard: {suite.name}", "", patients_line(suite, results_path), ""]
    lines += ["Plants:", "", *[f"- {p}" for p in plants(suite)], ""]
    found = tables(suite, results_path)
    for t in [*summary(found), *found]:
        lines += [f"## {t.title}", "", "| " + " | ".join(t.header) + " |", "|" + "---|" * len(t.header)]
        lines += ["| " + " | ".join(row) + " |" for row in t.rows]
        lines.append("")
    return "\n".join(lines)
