"""An experiment's report.md: every published cell beside ours with their
ratio, and each claimed ranking judged with an effect size, its bootstrap
interval and a three-way verdict (``exorehab.experiments.stats``).
"""

from __future__ import annotations

import math
from collections import defaultdict

from exorehab.experiments import stats
from exorehab.experiments.spec import Claim, Experiment

_MEASURE = {"sensor": "measured (sensor) angle, as the document reports", "true": "true joint angle"}

#: Columns of verdicts.csv (after ``experiment``): one row per claim cell and
#: one per claim (task, joint = "all", metric = "pooled": the geometric mean of its cells).
VERDICT_COLUMNS = [
    "experiment",
    "claim",
    "better",
    "worse",
    "task",
    "joint",
    "metric",
    "subjects",
    "ratio",
    "ci_low",
    "ci_high",
    "verdict",
]


def _claim_name(cl: Claim) -> str:
    return f"{cl.better} < {cl.worse} on {'+'.join(cl.metrics)}"


def judge_claim(exp: Experiment, cl: Claim, samples, subject_ids: list[str]) -> dict:
    """The claim's cells, each judged over the subjects that finished for
    both controllers in every cell (the others are named in ``dropped``)."""
    values: dict[tuple, dict[int, float]] = defaultdict(dict)
    for _, task, sid, ctl, joint, metric, seed, v in samples:
        if ctl in (cl.better, cl.worse) and metric in cl.metrics and (not cl.tasks or task.split(":")[0] in cl.tasks):
            values[(task, joint, metric, sid, ctl)][seed] = v
    cells = sorted({(t, j, m) for (t, j, m, _, c) in values if c == cl.better})
    complete = [
        s for s in subject_ids if all((t, j, m, s, c) in values for t, j, m in cells for c in (cl.better, cl.worse))
    ]
    dropped = [s for s in subject_ids if s not in complete and any(k[3] == s for k in values)]
    if not cells or not complete:
        return {"cells": [], "pooled": None, "dropped": dropped, "subjects": complete}

    def reps(key):
        return [v for _, v in sorted(values[key].items())]

    data = [
        ([reps((t, j, m, s, cl.better)) for s in complete], [reps((t, j, m, s, cl.worse)) for s in complete])
        for t, j, m in cells
    ]
    per, pooled = stats.judge(data, exp.seed)
    return {"cells": list(zip(cells, per, strict=True)), "pooled": pooled, "dropped": dropped, "subjects": complete}


def _ratio_text(ours: float | None, doc: float) -> str:
    if ours is None or not math.isfinite(ours):
        return "—"
    if doc == 0:
        return "—" if ours else "1"
    return f"{ours / doc:.3g}"


def report(exp: Experiment, rows, samples, people, quick: bool, failures=()) -> dict:
    ours = {(r[1], r[2], r[3], r[4], r[5]): r[6] for r in rows}
    own = [sid for sid, _, is_own in people if is_own]
    drawn = [sid for sid, _, is_own in people if not is_own]
    reps = 1 if quick else exp.repetitions
    lines = [
        f"# {exp.name}: {exp.title}",
        "",
        f"Document {exp.document}; robot `{exp.robot}`; metrics on the {_MEASURE[exp.measure]}; seed {exp.seed}"
        + (f", {reps} repetitions per trial (seeds {exp.seed}…{exp.seed + reps - 1})." if reps > 1 else "."),
        "",
        f"Subjects: the file's {', '.join(own)}"
        + (f", and {len(drawn)} drawn around them for the verdicts ({', '.join(drawn)})." if drawn else "."),
    ]
    if quick:
        lines += [
            "",
            "**Quick run** (the first subject of each kind, 2 s): numbers are not comparable with the document.",
        ]
    if exp.notes:
        lines += ["", exp.notes.strip()]
    lines += ["", "## Controllers", ""]
    for c in exp.controllers:
        lines.append(f"- **{c.key}** (`{c.name}`): `{c.params}`" + (f" — {c.provenance}" if c.provenance else ""))
    lines += [
        "",
        "## Published cells beside ours",
        "",
        "| task | subject | controller | joint | metric | document | ours | ours / document |",
        "|---|---|---|---|---|---|---|---|",
    ]
    logs = []
    for p in exp.published:
        v = ours.get((p.task, p.subject, p.controller, p.joint, p.metric))
        if v is not None and math.isfinite(v) and v > 0 and p.value > 0:
            logs.append(abs(math.log(v / p.value)))
        lines.append(
            f"| {p.task} | {p.subject} | {p.controller} | {p.joint} | {p.metric} | {p.value:g} | "
            + ("—" if v is None else f"{v:.3g}")
            + f" | {_ratio_text(v, p.value)} |"
        )
    if logs:
        within2 = sum(x <= math.log(2.0) for x in logs)
        lines += [
            "",
            f"{within2} of {len(logs)} comparable cells within a factor of 2 of the document's; "
            f"median |log(ours / document)| = {sorted(logs)[len(logs) // 2]:.2f}.",
        ]
    if failures:
        lines += [
            "",
            f"## Failed trials ({len(failures)}; not in metrics.csv, listed in failures.csv)",
            "",
            "| task | subject | controller | reason |",
            "|---|---|---|---|",
        ]
        lines += [f"| {t} | {s} | {c} | {why.replace('|', '/')} |" for _, t, s, c, why in failures]
    claims, verdicts = [], []
    lines += [
        "",
        "## Rankings",
        "",
        f"Each claim is judged over subjects × seeds: per cell the ratio of means {{better}} / {{worse}} with a "
        f"{stats.CONFIDENCE:.0%} two-stage bootstrap interval (subjects, then their seeds; {stats.BOOTSTRAP} "
        "resamples); **holds** when the interval lies below 1, **reversed** above 1, otherwise **no detectable "
        "difference**. The claim's verdict is that of the geometric mean of its cells.",
        "",
    ]
    ids = [sid for sid, _, _ in people]
    for cl in exp.claims:
        name = _claim_name(cl)
        j = judge_claim(exp, cl, samples, ids)
        counts = {v: sum(1 for _, c in j["cells"] if c.verdict == v) for v in (stats.HOLDS, stats.REVERSED)}
        counts[stats.NO_DIFFERENCE] = len(j["cells"]) - counts[stats.HOLDS] - counts[stats.REVERSED]
        pooled = j["pooled"]
        verdict = pooled.verdict if pooled else "not evaluated"
        claims.append(
            {
                "better": cl.better,
                "worse": cl.worse,
                "metrics": list(cl.metrics),
                "verdict": verdict,
                "ratio": pooled.ratio if pooled else math.nan,
                "ci": (pooled.low, pooled.high) if pooled else (math.nan, math.nan),
                "cells": len(j["cells"]),
                "counts": counts,
                "subjects": len(j["subjects"]),
                "dropped": j["dropped"],
            }
        )
        lines.append(
            f"- {cl.better} better than {cl.worse} on {', '.join(cl.metrics)}: **{verdict}**"
            + (f", ratio {stats.describe(pooled)}" if pooled else "")
            + f" ({len(j['subjects'])} subjects × {reps} seeds; cells: {counts[stats.HOLDS]} hold, "
            f"{counts[stats.NO_DIFFERENCE]} no detectable difference, {counts[stats.REVERSED]} reversed"
            + (f"; subjects not counted, a trial failed: {', '.join(j['dropped'])}" if j["dropped"] else "")
            + ")"
        )
        for (task, joint, metric), c in j["cells"]:
            if c.verdict != stats.HOLDS:
                lines.append(f"  - {task}/{joint}/{metric}: {stats.describe(c)} — {c.verdict}")
            verdicts.append([name, cl.better, cl.worse, task, joint, metric, c.n, c.ratio, c.low, c.high, c.verdict])
        if pooled:
            verdicts.append(
                [name, cl.better, cl.worse, "all", "all", "pooled", pooled.n, pooled.ratio, pooled.low, pooled.high]
                + [pooled.verdict]
            )
    return {"text": "\n".join(lines) + "\n", "claims": claims, "verdicts": verdicts}
