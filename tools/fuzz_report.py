"""Run the fuzzers of tests/fuzzing.py with a bigger budget and print the counts.

    PYTHONPATH=python python tools/fuzz_report.py [--examples N] [--seed S] [--only NAME]

For each fuzzer (controller parameters, task arguments, subject fields,
scenario fields, simulate's arguments, mutated experiment and suite files):
inputs tried, successes with finite outputs, clear errors, unclear errors,
crashes and silent wrong results — those whose fix is known to belong
elsewhere (the compiled core, the bench spec) counted apart with the reason —
then an example of each bad outcome. tests/test_fuzz.py
asserts the same property with small budgets. Exit status 1 if any crash,
silent wrong result or unclear error not known to be on the Rust side.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
import warnings

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import fuzzing as F  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import seed as hypothesis_seed  # noqa: E402

FUZZERS = {**F.API_FUZZERS, "experiment/suite files": F.file_cases}


def run(name: str, strategy, examples: int, seed: int, tally: F.Tally, elsewhere: dict) -> float:
    """Feed ``examples`` cases of ``strategy`` through ``outcome`` (no shrinking: every case counts)."""
    start = time.perf_counter()

    @settings(max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(strategy())
    def body(case):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kind, detail = F.outcome(case)
        if why := F.known(case, kind, detail):
            elsewhere[why] = elsewhere.get(why, 0) + 1
            kind = "known elsewhere"
        tally.add(name, case, (kind, detail))

    hypothesis_seed(seed)(body)()
    return time.perf_counter() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=2000, help="inputs per fuzzer")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", choices=sorted(FUZZERS), help="one fuzzer")
    args = ap.parse_args()
    tally, elsewhere = F.Tally(), {}
    cols = ("tried", "ok", "clear", "unclear", "crash", "silent", "known elsewhere")
    w = {c: max(len(c) + 2, 8) for c in cols}
    print(f"{'fuzzer':24s}" + "".join(f"{c:>{w[c]}s}" for c in cols) + f"{'time':>8s}")
    total: dict[str, int] = dict.fromkeys(cols, 0)
    for name, strategy in FUZZERS.items():
        if args.only and name != args.only:
            continue
        wall = run(name, strategy, args.examples, args.seed, tally, elsewhere)
        counts = tally.counts.get(name, {})
        row = {"tried": sum(counts.values()), **{c: counts.get(c, 0) for c in cols[1:]}}
        for c in cols:
            total[c] += row[c]
        print(f"{name:24s}" + "".join(f"{row[c]:>{w[c]}d}" for c in cols) + f"{wall:>7.1f}s", flush=True)
    print(f"{'total':24s}" + "".join(f"{total[c]:>{w[c]}d}" for c in cols))
    print(
        f"\nclear errors: {total['clear']}; crashes: {total['crash']}; silent wrong results: {total['silent']}; "
        f"unclear errors: {total['unclear']}; known and to be fixed elsewhere: {total['known elsewhere']}"
    )
    for why, n in elsewhere.items():
        print(f"  known ({n}): {why}")
    for (fuzzer, kind), seen in sorted(tally.examples.items()):
        if kind == "known elsewhere":
            continue
        print(f"\n{fuzzer}, {kind}:")
        for line in seen.values():
            print(f"  {line[:400]}")
    return 1 if total["crash"] or total["silent"] or total["unclear"] else 0


if __name__ == "__main__":
    sys.exit(main())
