"""Regenerate the controller tables of docs/controllers.md from the registry.

    python tools/make_controller_docs.py          # rewrite the generated section
    python tools/make_controller_docs.py --check  # exit 1 if it is not current

Everything between the two markers is derived from the declarations in
crates/core/src/control (through ``exorehab.controllers.SPECS``); edit those,
not the tables.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "controllers.md"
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


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true")
    args = p.parse_args()
    text = DOC.read_text()
    new = updated(text)
    if args.check:
        if new != text:
            print(f"{DOC} is not current: run python tools/make_controller_docs.py")
            return 1
        return 0
    DOC.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
