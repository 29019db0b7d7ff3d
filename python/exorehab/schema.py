"""The one strict base of every validated file and object (scenarios,
experiment files, suite files, tuned-gain files): unknown fields, wrong
types and non-finite numbers are errors naming the field; objects are
frozen. A field that may be infinite (e.g. "until the end") says so itself
with ``Field(allow_inf_nan=True)``.

Every file a user names is read through this module: ``read_text`` (and
``open_user_file`` for binary files such as recordings) takes regular files
only — not a directory, FIFO, device or socket, which would block or never
end — at most ``MAX_TEXT_BYTES`` of UTF-8 text (a leading byte-order mark is
accepted), errors naming the file. ``load_toml`` reads and validates a TOML
file, errors naming the file, the field, the value and what is allowed;
``output_dir`` checks an output folder can be made and written in before any
work is done.
"""

from __future__ import annotations

import math
import os
import pathlib
import re
import stat
import tempfile
import tomllib
import types
import typing
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError, model_validator

__all__ = [
    "MAX_SEED",
    "MAX_TEXT_BYTES",
    "SafeName",
    "Strict",
    "check_number",
    "check_seed",
    "describe",
    "load_toml",
    "open_user_file",
    "output_dir",
    "output_file",
    "read_text",
    "read_toml",
]

#: The largest text file (experiment, suite, scenario, task, tuned-gains
#: file) read: the repository's largest is ≈ 20 kB; 4 MiB is far above any
#: written by hand and far below what would strain memory (issue 15, item 10:
#: ``from = "/dev/zero"`` read until memory ran out).
MAX_TEXT_BYTES = 4 * 1024 * 1024

_UNSAFE = re.compile(r"[/\\\x00-\x1f]")
_BOM = b"\xef\xbb\xbf"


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


def _admits(ann, kind: str) -> bool:
    """Whether annotation ``ann`` takes a value of ``kind`` ("text", "bool",
    "number") as it is, without pydantic's lax coercions."""
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if ann is typing.Any or ann is object:
        return True
    if origin is Annotated:
        return _admits(args[0], kind)
    if origin in (typing.Union, types.UnionType):
        return any(_admits(a, kind) for a in args)
    if origin is Literal:
        return any(
            (kind == "text" and isinstance(a, str))
            or (kind == "bool" and isinstance(a, bool))
            or (kind == "number" and isinstance(a, (int, float)) and not isinstance(a, bool))
            for a in args
        )
    return {"text": ann is str, "bool": ann is bool, "number": ann in (int, float)}[kind]


def _silent_coercion(ann, v, where: str = "") -> str | None:
    """What pydantic's lax mode would quietly turn into something else: text
    or a boolean where a number goes ("2.0" → 2.0, true → 1.0), a number or
    text where a flag goes ("yes" → True) — inside lists, tuples and dicts too."""
    if isinstance(v, (str, bytes)) and not _admits(ann, "text") and (_admits(ann, "number") or _admits(ann, "bool")):
        return f"{where}text, not a {'number' if _admits(ann, 'number') else 'flag (true or false)'}"
    if isinstance(v, bool) and not _admits(ann, "bool") and _admits(ann, "number"):
        return f"{where}a flag, not a number"
    if isinstance(v, (int, float)) and not isinstance(v, bool) and _admits(ann, "bool") and not _admits(ann, "number"):
        return f"{where}a number, not a flag (true or false)"
    members = [ann]
    while any(typing.get_origin(m) in (Annotated, typing.Union, types.UnionType) for m in members):
        members = [
            a
            for m in members
            for a in (
                typing.get_args(m)[:1]
                if typing.get_origin(m) is Annotated
                else typing.get_args(m)
                if typing.get_origin(m) in (typing.Union, types.UnionType)
                else (m,)
            )
        ]
    if isinstance(v, (list, tuple)):
        for m in members:
            origin, args = typing.get_origin(m), typing.get_args(m)
            if origin in (list, tuple) and args:
                items = args if origin is tuple and Ellipsis not in args else [args[0]] * len(v)
                for k, (a, x) in enumerate(zip(items, v, strict=False)):
                    if found := _silent_coercion(a, x, f"{where}[{k}]: "):
                        return found
                return None
    if isinstance(v, dict):
        for m in members:
            if typing.get_origin(m) is dict and len(typing.get_args(m)) == 2:
                for k, x in v.items():
                    if found := _silent_coercion(typing.get_args(m)[1], x, f"{where}[{k!r}]: "):
                        return found
                return None
    return None


class Strict(BaseModel):
    """Strict, frozen, finite: the base of every schema. Beyond pydantic's
    own checks, a value is never quietly converted: text or a boolean where
    a number goes, or a number where a flag goes, is an error naming the field."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_silent_coercion(cls, data):
        if isinstance(data, dict):
            for name, f in cls.model_fields.items():
                key = f.alias or name
                if key in data and (found := _silent_coercion(f.annotation, data[key])):
                    raise ValueError(f"{key} = {_value(data[key])}: {found}")
        return data


#: Seeds are unsigned 64-bit integers in the compiled core.
MAX_SEED = 2**64 - 1


def check_seed(seed, name: str = "seed") -> int:
    """An integer seed in [0, 2⁶⁴ − 1] (the core's u64), as an int; else an error naming ``name``."""
    import numbers

    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= int(seed) <= MAX_SEED:
        raise ValueError(f"{name}: {seed!r} must be an integer in [0, 2**64 - 1]")
    return int(seed)


def check_number(
    name: str,
    value,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    allow_inf: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a float in the interval [low, high] (``low_open`` /
    ``high_open``: that end excluded), finite unless ``allow_inf``; anything
    else — a string, None, NaN, out of range — is an error naming ``name``,
    the value and the interval."""
    import numbers

    interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}{' ' + unit if unit else ''}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: {value!r} must be a number in {interval}")
    v = float(value)
    bad = math.isnan(v) or (math.isinf(v) and not allow_inf)
    bad = bad or v < low or v > high or (low_open and v == low) or (high_open and v == high)
    if bad:
        raise ValueError(
            f"{name}: {value!r} must be {'a finite number' if not allow_inf else 'a number'} in {interval}"
        )
    return v


# --------------------------------------------------------------------------
# Reading the files a user names
# --------------------------------------------------------------------------


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _not_regular(path, what: str, mode: int) -> ValueError:
    return ValueError(f"{path}: the {what} file is {_kind(mode)}; only a regular file is read")


def open_user_file(path, what: str):
    """``path`` opened for reading in binary: it must be an existing regular
    file. It is opened without blocking (a FIFO would wait for a writer
    forever) and checked again on the open descriptor (the path may change
    in between). Errors name the file and ``what`` it was meant to be."""
    path = pathlib.Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such {what} file") from None
    except OSError as e:  # a path through a file, too long, a loop of links
        raise ValueError(f"{path}: cannot read the {what} file: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise _not_regular(path, what, st.st_mode)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such {what} file") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read the {what} file: {e.strerror or e}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise _not_regular(path, what, st.st_mode)
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def read_text(path, what: str, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` (at most ``max_bytes``;
    a leading byte-order mark is dropped). Errors name the file."""
    with open_user_file(path, what) as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ValueError(f"{path}: the {what} file is larger than {max_bytes} bytes; is it the right file?")
    if data.startswith(_BOM):  # written by some Windows editors; TOML files are UTF-8 either way
        data = data[len(_BOM) :]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(
            f"{path}: the {what} file is not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start}); "
            "is it a binary file?"
        ) from None


def read_toml(path, what: str) -> dict:
    """A TOML file's table (``read_text``); errors name the file."""
    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {e}") from None


# --------------------------------------------------------------------------
# Output folders and files, checked before any work
# --------------------------------------------------------------------------


def output_dir(path, what: str = "output folder") -> pathlib.Path:
    """``path`` as a folder that exists (made if need be) and can be written
    in — tried by creating and removing a temporary file — before any work
    is done (issue 15, item 9: a read-only --out failed after every trial).
    An empty path is an error, not the current folder."""
    if path is None or (isinstance(path, str) and not path.strip()):
        raise ValueError(f"{what}: an empty path; name a folder (e.g. out/NAME)")
    p = pathlib.Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ValueError(f"{p}: the {what} is a file, not a folder") from None
    except OSError as e:  # read-only, permission, a file in the path
        raise ValueError(f"{p}: cannot make the {what}: {e.strerror or e}") from None
    if not p.is_dir():
        raise ValueError(f"{p}: the {what} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=p, prefix=".exorehab-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ValueError(f"{p}: cannot write in the {what}: {e.strerror or e}") from None
    return p


def output_file(path, what: str, force: bool = False) -> pathlib.Path:
    """A file to write: its folder made and writable (``output_dir``), and
    the file not already there unless ``force``."""
    if path is None or (isinstance(path, str) and not path.strip()):
        raise ValueError(f"{what}: an empty path; name a file")
    p = pathlib.Path(path)
    if p.is_dir():
        raise ValueError(f"{p}: the {what} is a folder; name a file")
    output_dir(p.parent, f"folder of the {what}")
    if p.exists() and not force:
        raise ValueError(f"{p}: the {what} exists; refusing to overwrite it (--force replaces it)")
    return p


# --------------------------------------------------------------------------
# Validation errors in one line
# --------------------------------------------------------------------------


def _loc(loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _value(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


_SCALAR_TAGS = {"float", "int", "str", "bool", "none", "bytes"}


def _field_parts(loc) -> tuple:
    """``loc`` without the union members pydantic adds (``dict[str,float]``,
    ``float``, ``function-after[…]``): the field as the file spells it."""
    return tuple(p for p in loc if isinstance(p, int) or ("[" not in p and p not in _SCALAR_TAGS))


def _either(msgs: list[str]) -> str:
    """Alternatives in one sentence: "Input should be a valid dictionary or a valid number"."""
    head = "Input should be "
    if len(msgs) > 1 and all(m.startswith(head) for m in msgs):
        return head + " or ".join(m[len(head) :] for m in msgs)
    return " or ".join(msgs)


def describe(e: ValidationError, limit: int = 5) -> str:
    """A pydantic error in one line: each failing field (``tasks[1].frequency_hz``),
    the value given (when short) and what is allowed (the alternatives of a
    union joined by "or")."""
    fields: dict[tuple, tuple[object, list[str]]] = {}
    for err in e.errors(include_url=False):
        msg = str(err.get("msg", "")).removeprefix("Value error, ").removeprefix("Assertion failed, ")
        loc = _field_parts(err.get("loc", ()))
        given = err.get("input")
        shown = (
            "" if isinstance(given, (dict, list)) or not loc or err.get("type") == "missing" else f" = {_value(given)}"
        )
        msgs = fields.setdefault(loc, (shown, []))[1]
        if msg not in msgs:
            msgs.append(msg)
    parts = [f"{_loc(loc)}{shown}: {_either(msgs)}" if loc else _either(msgs) for loc, (shown, msgs) in fields.items()]
    more = len(parts) - limit
    return "; ".join(parts[:limit]) + (f"; and {more} more" if more > 0 else "")


def load_toml(model: type[BaseModel], path, what: str):
    """Validate a TOML file into `model`; errors name the file, the field, the value and what is allowed."""
    path = pathlib.Path(path)
    data = read_toml(path, what)
    for holder in [data, *data.get("entries", [])] if isinstance(data, dict) else []:
        if isinstance(holder, dict) and isinstance(holder.get("controllers"), list):
            holder["controllers"] = [_included(c, path) for c in holder["controllers"]]
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ValueError(f"{path}: {describe(e)}") from e
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e


def _included(entry, path: pathlib.Path):
    """A controller entry ``{ from = "FILE" }`` is FILE's (first) controller
    entry — a tuned-gains file written by ``exorehab tune`` — with the
    entry's other keys overriding it; FILE is relative to the including file."""
    if not isinstance(entry, dict) or "from" not in entry:
        return entry
    if not isinstance(entry["from"], str) or not entry["from"].strip():
        raise ValueError(f"{path}: controller from = {entry['from']!r}: expected the path of a tuned-gains file")
    source = (path.parent / entry["from"]).resolve()
    where = f"{path}: controller from = {entry['from']!r}"
    try:
        found = read_toml(source, "tuned-gains").get("controllers", [])
    except FileNotFoundError:
        raise ValueError(f"{where}: no such file ({source})") from None
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    if not isinstance(found, list) or not found or not isinstance(found[0], dict):
        raise ValueError(f"{where}: the file has no [[controllers]] entry")
    merged = {**found[0], **{k: v for k, v in entry.items() if k != "from"}}
    if "provenance" not in entry:
        merged["provenance"] = f"{entry['from']}: {found[0].get('provenance', '')}".rstrip(": ")
    return merged
