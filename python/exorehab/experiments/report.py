"""An experiment's report.md: every published cell beside ours, each claimed
ranking checked cell by cell.
"""

from __future__ import annotations

import math

from exorehab.experiments.spec import Experiment

_MEASURE = {"sensor": "measured (sensor) angle, as the document reports", "true": "true joint angle"}


def report(exp: Experiment, rows, quick: bool, failures=()) -> dict:
    ours = {(r[1], r[2], r[3], r[4], r[5]): r[6] for r in rows}
    lines = [
        f"# {exp.name}: {exp.title}",
        "",
        f"Document {exp.document}; robot `{exp.robot}`; metrics on the {_MEASURE[exp.measure]}; seed {exp.seed}"
        + (
            f", mean of {exp.repetitions} repetitions (seeds {exp.seed}…{exp.seed + exp.repetitions - 1})."
            if exp.repetitions > 1 and not quick
            else "."
        ),
    ]
    if quick:
        lines += ["", "**Quick run** (one subject, 2 s): numbers are not comparable with the document."]
    if exp.notes:
        lines += ["", exp.notes.strip()]
    lines += ["", "## Controllers", ""]
    for c in exp.controllers:
        lines.append(f"- **{c.key}** (`{c.name}`): `{c.params}`" + (f" — {c.provenance}" if c.provenance else ""))
    lines += [
        "",
        "## Published cells beside ours",
        "",
        "| task | subject | controller | joint | metric | document | ours |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in exp.published:
        v = ours.get((p.task, p.subject, p.controller, p.joint, p.metric))
        lines.append(
            f"| {p.task} | {p.subject} | {p.controller} | {p.joint} | {p.metric} | {p.value:g} | "
            + ("—" if v is None else f"{v:.3g}")
            + " |"
        )
    if failures:
        lines += [
            "",
            f"## Failed trials ({len(failures)}; not in metrics.csv, listed in failures.csv)",
            "",
            "| task | subject | controller | reason |",
            "|---|---|---|---|",
        ]
        lines += [f"| {t} | {s} | {c} | {why.replace('|', '/')} |" for _, t, s, c, why in failures]
    failed = {(t.split(":")[0], s, c) for _, t, s, c, _ in failures}
    claims = []
    lines += ["", "## Rankings", ""]
    for cl in exp.claims:
        held, total, fails = 0, 0, []
        for (task, subj, ctl, joint, metric), v in ours.items():
            if ctl != cl.better or metric not in cl.metrics or (cl.tasks and task not in cl.tasks):
                continue
            w = ours.get((task, subj, cl.worse, joint, metric))
            if w is None or not (math.isfinite(v) or math.isfinite(w)):
                continue
            total += 1
            ok = (v < w) if math.isfinite(v) and math.isfinite(w) else math.isfinite(v)
            held += ok
            if not ok:
                fails.append(f"{task}/{subj}/{joint}/{metric}: {cl.better} {v:.3g} vs {cl.worse} {w:.3g}")
        # Trials of either controller that failed: their cells are not counted (said so beside the verdict).
        lost = sum(1 for t, s, c in failed if c in (cl.better, cl.worse) and (not cl.tasks or t in cl.tasks))
        claims.append(
            {"better": cl.better, "worse": cl.worse, "held": held, "total": total, "failures": fails, "failed": lost}
        )
        verdict = "holds" if total and held == total else ("does not hold" if total else "not evaluated")
        lines.append(
            f"- {cl.better} better than {cl.worse} on {', '.join(cl.metrics)}: **{verdict}** ({held}/{total} cells"
            + (f"; {lost} failed trials not counted)" if lost else ")")
        )
        lines += [f"  - fails: {f}" for f in fails]
    return {"text": "\n".join(lines) + "\n", "claims": claims}
