"""Generate docs/api.md from the public Python API's docstrings.

Run: python tools/make_api_docs.py   (a test checks the committed file is current)
"""

from __future__ import annotations

import importlib
import inspect
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODULES = [
    "exorehab.robots",
    "exorehab.tasks",
    "exorehab.subjects",
    "exorehab.scenario",
    "exorehab.simulation",
    "exorehab.controllers",
    "exorehab.kinematics",
    "exorehab.active",
    "exorehab.metrics",
    "exorehab.experiments",
    "exorehab.bench",
    "exorehab.tune",
]


def _doc(obj) -> str:
    d = inspect.getdoc(obj) or ""
    return d.split("\n\n")[0].replace("\n", " ").strip()


def _signature(obj) -> str:
    try:
        return str(inspect.signature(obj))
    except (TypeError, ValueError):
        return ""


def render() -> str:
    lines = [
        "# API reference",
        "",
        "Generated from the docstrings by `tools/make_api_docs.py`; the first paragraph of each.",
        "`exorehab` itself exports `Robot`, `Subject`, `Scenario`, `Trial`, `simulate`, `plant_model`,",
        "`ModelError`, `Unreachable` and the modules below. `Robot` (compiled) methods: see `help(ex.Robot)`.",
        "",
    ]
    for name in MODULES:
        mod = importlib.import_module(name)
        lines += [f"## `{name}`", "", _doc(mod), ""]
        public = getattr(mod, "__all__", [n for n in vars(mod) if not n.startswith("_")])
        for item in public:
            obj = getattr(mod, item, None)
            if obj is None or inspect.ismodule(obj):
                continue
            kind = "class" if inspect.isclass(obj) else "function" if callable(obj) else "value"
            sig = _signature(obj) if kind != "value" else ""
            lines.append(f"- **`{item}{sig}`** ({kind}) — {_doc(obj) if kind != 'value' else type(obj).__name__}")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    (ROOT / "docs" / "api.md").write_text(render())
    print("wrote docs/api.md")
