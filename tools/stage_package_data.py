"""Copy the data folders (exorehab.resources.FOLDERS: experiments, suites,
tuned, models) into python/exorehab/data for a wheel build, or remove the copy.

A wheel has no repository beside it, so the shipped experiment files, suites,
tuned gains and models travel inside the package, with their layout (their
relative references resolve the same). The copy is a build artefact
(git-ignored, listed in pyproject's maturin `include`); `make wheel` stages it,
builds and removes it, so an editable install never runs from a stale copy
(`exorehab.resources.root` prefers the checkout anyway).

Usage: python tools/stage_package_data.py [stage|clean]
"""

from __future__ import annotations

import pathlib
import shutil
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT / "python" / "exorehab" / "data"
FOLDERS = ("experiments", "suites", "tuned", "models")  # = exorehab.resources.FOLDERS (a test checks)
PATTERNS = ("*.toml", "*.urdf", "*.md")


def stage() -> int:
    clean()
    count = 0
    for folder in FOLDERS:
        for pattern in PATTERNS:
            for src in sorted((ROOT / folder).rglob(pattern)):
                dst = DATA / src.relative_to(ROOT)
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dst)
                count += 1
    return count


def clean() -> None:
    if DATA.exists():
        shutil.rmtree(DATA)


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "stage"
    if what == "stage":
        print(f"staged {stage()} files into {DATA.relative_to(ROOT)}")
    elif what == "clean":
        clean()
    else:
        sys.exit(f"usage: {sys.argv[0]} [stage|clean]")
