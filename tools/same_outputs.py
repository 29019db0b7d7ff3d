"""Prove that a change leaves every result bit-identical.

    python tools/same_outputs.py digest --out DIR [--quick] [--workers N]
        runs every experiment file (``exorehab run``) and the default suite
        (``exorehab bench``) through the command line of the exorehab that
        ``python -m exorehab`` imports, and writes DIR/digests.json: the
        SHA-256 of every metrics.csv and of the suite's results.csv.
    python tools/same_outputs.py compare BEFORE.json AFTER.json
        lists every file whose digest differs (or is missing); exit 1 if any.
    python tools/same_outputs.py rehash DIR
        recomputes DIR/digests.json from the CSV files kept in DIR.

Digests are of the CSV content with the columns added since (ADDED_COLUMNS)
removed: every value and every other column must match byte for byte.

To check a refactor: run ``digest`` on the commit before it (e.g. a copy of
that tree imported through PYTHONPATH=COPY/python) and on the work tree,
then ``compare``. The full run (every experiment, the whole default suite)
takes about 25 min on 2 cores; ``--quick`` (shortened experiments, the quick
suite) about 3 min.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


# Columns added since a baseline, dropped before hashing so that a digest
# compares every value and every other column byte for byte: ``measured_on``
# (what each row is computed on) joined metrics.csv and results.csv with the
# architecture change.
ADDED_COLUMNS = ("measured_on",)


def _sha(path: pathlib.Path) -> str:
    """SHA-256 of the CSV with ADDED_COLUMNS removed, rewritten as csv.writer writes it."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, name in enumerate(rows[0]) if name not in ADDED_COLUMNS]
    buf = io.StringIO()
    csv.writer(buf).writerows([r[i] for i in keep] for r in rows)
    return hashlib.sha256(buf.getvalue().encode()).hexdigest()


def _exorehab(*args: str) -> None:
    cmd = [sys.executable, "-m", "exorehab", *args]
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-4000:]}")


def digest(out: pathlib.Path, quick: bool, workers: int, root: pathlib.Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    flags = ["--quick"] if quick else []
    digests = {}
    for exp in sorted((root / "experiments").glob("*.toml")):
        d = out / "experiments" / exp.stem
        _exorehab("run", str(exp), "--out", str(d), *flags)
        digests[f"experiments/{exp.stem}/metrics.csv"] = _sha(d / "metrics.csv")
        print(f"{exp.stem}: {digests[f'experiments/{exp.stem}/metrics.csv'][:16]}", flush=True)
    d = out / "suite"
    _exorehab("bench", str(root / "suites" / "default.toml"), "--out", str(d), "--workers", str(workers), *flags)
    digests["suite/results.csv"] = _sha(d / "results.csv")
    print(f"suite: {digests['suite/results.csv'][:16]}", flush=True)
    (out / "digests.json").write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
    return digests


def compare(before: pathlib.Path, after: pathlib.Path) -> int:
    a, b = json.loads(before.read_text()), json.loads(after.read_text())
    bad = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    for k in bad:
        print(f"DIFFERS  {k}: {a.get(k, 'missing')[:16]} → {b.get(k, 'missing')[:16]}")
    print(f"{len(set(a) | set(b)) - len(bad)} identical, {len(bad)} differ")
    return 1 if bad else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("digest")
    d.add_argument("--out", required=True, type=pathlib.Path)
    d.add_argument("--quick", action="store_true")
    d.add_argument("--workers", type=int, default=2)
    d.add_argument("--root", type=pathlib.Path, default=ROOT, help="tree whose experiments/ and suites/ are run")
    r = sub.add_parser("rehash")
    r.add_argument("dir", type=pathlib.Path)
    c = sub.add_parser("compare")
    c.add_argument("before", type=pathlib.Path)
    c.add_argument("after", type=pathlib.Path)
    args = p.parse_args()
    if args.cmd == "digest":
        digest(args.out, args.quick, args.workers, args.root)
        return 0
    if args.cmd == "rehash":
        digests = {str(p.relative_to(args.dir)): _sha(p) for p in sorted(args.dir.glob("experiments/*/metrics.csv"))}
        digests["suite/results.csv"] = _sha(args.dir / "suite" / "results.csv")
        (args.dir / "digests.json").write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
