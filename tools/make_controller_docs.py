"""Regenerate what is derived from the controller registry: the tables of
docs/controllers.md and the type stub python/exorehab/controllers.pyi (the
classes are made at import time; the stub gives type checkers and editors
their signatures and docstrings).

    python tools/make_controller_docs.py          # rewrite both
    python tools/make_controller_docs.py --check  # exit 1 if either is not current

Everything between the two markers of the docs, and the whole stub, is
derived from the declarations in crates/core/src/control (through
``exorehab.controllers.SPECS``); edit those, not the outputs.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "controllers.md"
STUB = ROOT / "python" / "exorehab" / "controllers.pyi"
BEGIN = "<!-- generated from the registry by tools/make_controller_docs.py: begin -->"
END = "<!-- generated from the registry by tools/make_controller_docs.py: end -->"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")


def render() -> str:
    from exorehab.controllers import SPECS, _default_text, python_name

    out = [
        BEGIN,
        "",
        "| name | Python | what | source | needs | file |",
        "|---|---|---|---|---|---|",
    ]
    for s in SPECS.values():
        needs = ", ".join(s["requires"]) or "—"
        if s["uses"]:
            needs += f" (uses {', '.join(s['uses'])})"
        file = s["file"]
        out.append(
            f"| {s['name']} | `{python_name(s['name'])}()` | {_cell(s['summary'])} | {_cell(s['source'])} "
            f"| {needs} | `{file}` |"
        )
    for s in SPECS.values():
        out += ["", f"### {s['name']}", ""]
        if not s["params"]:
            out.append("No parameters.")
            continue
        out += [
            "| parameter | unit | shape | default | valid | tuned over | meaning | equation |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for p in s["params"]:
            shape = {"per_joint": "per joint", "fixed": f"{p['length']} values"}.get(p["shape"], p["shape"])
            search = "—" if p["search"] is None else f"{p['search'][0]:g} – {p['search'][1]:g}"
            out.append(
                f"| `{p['name']}` | {p['unit'] or '—'} | {shape} | {_cell(_default_text(p))} | {p['bounds_text']} "
                f"| {search} | {_cell(p['meaning'])} | {_cell(p['equation']) or '—'} |"
            )
    out += ["", END]
    return "\n".join(out)


def updated(text: str) -> str:
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{DOC}: the markers of the generated section are missing")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + render() + tail


_TYPES = {
    "per_joint": "PerJoint",
    "fixed": "float | Sequence[float]",
    "scalar": "float",
    "count": "int",
    "flag": "bool",
}

_STUB_HEAD = """# Generated from the controller registry by tools/make_controller_docs.py; do not edit.
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

PerJoint = float | Sequence[float] | Mapping[str, float] | np.ndarray
SPECS: dict[str, dict[str, Any]]

def python_name(name: str) -> str: ...
def names() -> list[str]: ...
def search_space(name: str) -> dict[str, tuple[float, float]]: ...
def by_name(name: str, **params: Any) -> Controller: ...

class Controller:
    name: str
    params: dict[str, Any]
    def __init__(self, **params: Any) -> None: ...
    def spec(self, robot: Any) -> dict[str, Any]: ...
"""

QUOTES = '"' * 3


def render_stub() -> str:
    from exorehab.controllers import SPECS, _doc, python_name

    out = [_STUB_HEAD]
    for s in SPECS.values():
        args = "".join(f", {python_name(p['name'])}: {_TYPES[p['shape']]} | None = None" for p in s["params"])
        star = ", *" if s["params"] else ""
        doc = "\n".join(("    " + line).rstrip() for line in _doc(s).replace(QUOTES, "'" * 3).split("\n")).lstrip()
        out.append(
            f"\nclass {python_name(s['name'])}(Controller):\n    {QUOTES}{doc}\n    {QUOTES}\n\n"
            f"    def __init__(self{star}{args}) -> None: ...\n"
        )
    return "".join(out)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true")
    args = p.parse_args()
    stale = []
    for path, new in ((DOC, updated(DOC.read_text())), (STUB, render_stub())):
        if path.exists() and path.read_text() == new:
            continue
        stale.append(str(path))
        if not args.check:
            path.write_text(new)
    if args.check and stale:
        print(f"not current: {', '.join(stale)}; run python tools/make_controller_docs.py")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
