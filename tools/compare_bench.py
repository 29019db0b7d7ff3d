"""Compare two bench folders of the same suite: the leaderboard's order per
table, and every metric's change, per run and in the tables' means.

Usage: .venv/bin/python tools/compare_bench.py out/bench_before out/bench_after
(issue 19: the suite's results after a speed change, held to its tolerance).
"""

from __future__ import annotations

import sys

import pandas as pd

from exorehab import bench as S

KEY = ["robot", "scenario", "task", "controller"]


def _tables(folder: str) -> dict[str, list[str]]:
    spec = S.load("suites/default.toml")
    return {t.title: [row[0] for row in t.rows] for t in S.tables(spec, f"{folder}/results.csv")}


def main(before: str, after: str) -> None:
    a = pd.read_csv(f"{before}/results.csv")
    b = pd.read_csv(f"{after}/results.csv")
    cols = [*KEY, "subject", "joint", "metric"]
    m = a.merge(b, on=cols, suffixes=("_before", "_after"))
    if len(m) != len(a) or len(m) != len(b):
        print(f"rows: before {len(a)}, after {len(b)}, matched {len(m)}")
    m = m[~m.metric.isin(["failed", "unstable"])]
    denom = m.value_before.abs().where(m.value_before.abs() > 1e-12)
    rel = ((m.value_after - m.value_before).abs() / denom).dropna()
    print(
        f"per run and metric ({len(rel)} values): median change {100 * rel.median():.2f} %, "
        f"p90 {100 * rel.quantile(0.9):.2f} %, within 1 %: {100 * (rel <= 0.01).mean():.1f} %"
    )
    means = m.groupby([*KEY, "joint", "metric"])[["value_before", "value_after"]].mean()
    d = (means.value_after - means.value_before).abs() / means.value_before.abs().where(
        means.value_before.abs() > 1e-12
    )
    d = d.dropna()
    print(
        f"means over patients ({len(d)} values): median change {100 * d.median():.2f} %, "
        f"p90 {100 * d.quantile(0.9):.2f} %, within 1 %: {100 * (d <= 0.01).mean():.1f} %"
    )
    for metric in ("rms_error", "rms_torque", "mae_deg", "rms_cartesian_error_m"):
        dm = d.xs(metric, level="metric", drop_level=False) if metric in d.index.get_level_values("metric") else None
        if dm is not None and len(dm):
            share, top = 100 * (dm <= 0.01).mean(), 100 * dm.max()
            print(f"  {metric}: means within 1 %: {share:.1f} % of {len(dm)}, largest {top:.2f} %")
    ta, tb = _tables(before), _tables(after)
    same = [t for t in ta if ta[t] == tb.get(t)]
    print(f"leaderboard tables with the same order: {len(same)} of {len(ta)}")
    for t in ta:
        if ta[t] != tb.get(t):
            swaps = [(x, y) for i, (x, y) in enumerate(zip(ta[t], tb.get(t, []), strict=False)) if x != y]
            print(f"  {t}: before {ta[t]}")
            print(f"  {' ' * len(t)}  after  {tb.get(t)}  ({len(swaps)} places differ)")


if __name__ == "__main__":
    main(*sys.argv[1:3])
