"""The one strict base of every validated file and object (scenarios,
experiment files, suite files, tuned-gain files): unknown fields, wrong
types and non-finite numbers are errors naming the field; objects are
frozen. A field that may be infinite (e.g. "until the end") says so itself
with ``Field(allow_inf_nan=True)``.

``load_toml`` reads and validates a TOML file, errors naming the file.
"""

from __future__ import annotations

import pathlib
import re
import tomllib
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict

__all__ = ["SafeName", "Strict", "load_toml"]

_UNSAFE = re.compile(r"[/\\\x00-\x1f]")


def _safe_name(v: str) -> str:
    # Names become file names under --out (figures, recordings): a "/" or
    # ".." would write outside it (issue 15, item 9).
    if not v or len(v) > 100 or v in (".", "..") or v != v.strip() or _UNSAFE.search(v):
        raise ValueError(
            f"name {v!r} must be 1–100 characters without '/', '\\', control characters or surrounding spaces, "
            "and not '.' or '..' (it becomes a file name)"
        )
    return v


#: A name that becomes part of a file name: no path separators, no '..'.
SafeName = Annotated[str, AfterValidator(_safe_name)]


class Strict(BaseModel):
    """Strict, frozen, finite: the base of every schema."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def load_toml(model: type[BaseModel], path, what: str):
    """Validate a TOML file into `model`; errors name the file (and pydantic the field)."""
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such {what} file")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {e}") from e
    for holder in [data, *data.get("entries", [])] if isinstance(data, dict) else []:
        if isinstance(holder, dict) and isinstance(holder.get("controllers"), list):
            holder["controllers"] = [_included(c, path) for c in holder["controllers"]]
    try:
        return model.model_validate(data)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e


def _included(entry, path: pathlib.Path):
    """A controller entry ``{ from = "FILE" }`` is FILE's (first) controller
    entry — a tuned-gains file written by ``exorehab tune`` — with the
    entry's other keys overriding it; FILE is relative to the including file."""
    if not isinstance(entry, dict) or "from" not in entry:
        return entry
    source = (path.parent / str(entry["from"])).resolve()
    if not source.exists():
        raise ValueError(f"{path}: controller from = {entry['from']!r}: no such file ({source})")
    try:
        found = tomllib.loads(source.read_text()).get("controllers", [])
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: controller from = {entry['from']!r}: not valid TOML: {e}") from e
    if not found:
        raise ValueError(f"{path}: controller from = {entry['from']!r}: the file has no [[controllers]] entry")
    merged = {**found[0], **{k: v for k, v in entry.items() if k != "from"}}
    if "provenance" not in entry:
        merged["provenance"] = f"{entry['from']}: {found[0].get('provenance', '')}".rstrip(": ")
    return merged
