"""Generate docs/api.md from the public Python API's docstrings.

Run: python tools/make_api_docs.py   (a test checks the committed file is current)
"""

from __future__ import annotations

import importlib
import inspect
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODULES = [
    "exorehab.robots",
    "exorehab.tasks",
    "exorehab.subjects",
    "exorehab.scenario",
    "exorehab.calibration",
    "exorehab.simulation",
    "exorehab.controllers",
    "exorehab.kinematics",
    "exorehab.active",
    "exorehab.metrics",
    "exorehab.experiments",
    "exorehab.bench",
    "exorehab.runtime",
    "exorehab.log",
    "exorehab.tune",
]


def _doc(obj) -> str:
    # A class's own docstring only: not one inherited from a base (pydantic's BaseModel has a long one).
    d = obj.__dict__.get("__doc__") if inspect.isclass(obj) else inspect.getdoc(obj)
    d = inspect.cleandoc(d or "")
    return d.split("\n\n")[0].replace("\n", " ").strip()


def _robot() -> list[str]:
    """Every method and property of the compiled Robot, with its signature and first doc line."""
    from exorehab import Robot

    lines = ["## `exorehab.Robot`", "", _doc(Robot), ""]
    for name, member in sorted(vars(Robot).items()):
        if name.startswith("_"):
            continue
        obj = getattr(Robot, name)
        if inspect.isdatadescriptor(member):
            lines.append(f"- **`{name}`** (property) — {_doc(member)}")
            continue
        sig = (getattr(obj, "__text_signature__", None) or "()").replace("($self, ", "(").replace("($self)", "()")
        kind = (
            "static method"
            if isinstance(member, staticmethod) or "$self" not in (getattr(obj, "__text_signature__", "") or "")
            else "method"
        )
        lines.append(f"- **`{name}{sig}`** ({kind}) — {_doc(obj)}")
    return [*lines, ""]


def _readable(sig: str) -> str:
    # Validated name fields are `SafeName` (exorehab.schema); pydantic spells
    # them out with the validator's address, which changes from run to run.
    return re.sub(
        r"(?:typing\.)?Annotated\[str, AfterValidator\(func=<function _safe_name at 0x[0-9a-f]+>\)\]", "SafeName", sig
    )


def _signature(obj) -> str:
    try:
        return _readable(str(inspect.signature(obj)))
    except (TypeError, ValueError):
        return ""


def render() -> str:
    lines = [
        "# API reference",
        "",
        "Generated from the docstrings by `tools/make_api_docs.py`; the first paragraph of each.",
        "`exorehab` itself exports `Robot`, `Subject`, `Scenario`, `Trial`, `simulate`, `plant_model`,",
        "`ModelError`, `Unreachable` and the modules below.",
        "",
        *_robot(),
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
