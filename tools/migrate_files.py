"""Migrate experiment and suite files to the unit-suffixed task fields.

    python tools/migrate_files.py FILE...   # rewrites each file in place, comments kept

Task fields gained their units (``duration`` → ``duration_s``, ``frequency``
→ ``frequency_hz``, ``phase`` → ``phase_rad``, …; the full map is
``exorehab.experiments.spec.RENAMED``), and so did an impulse's ``time`` and
``duration`` and a patient's ``hold`` and ``stop_time``. Old spellings are
refused with an error naming the new one; this rewrites them. Only keys
inside task tables (``[[tasks]]``, ``[[entries.tasks]]``) and their inline
``impulse = {…}`` / ``patient = {…}`` tables are touched.
"""

from __future__ import annotations

import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from exorehab.experiments.spec import RENAMED, RENAMED_IMPULSE, RENAMED_PATIENT  # noqa: E402
from exorehab.schema import read_text  # noqa: E402

TASK_HEADER = re.compile(r"^\s*\[\[(entries\.)?tasks\]\]\s*(#.*)?$")
ANY_HEADER = re.compile(r"^\s*\[\[?[A-Za-z_][\w.]*\]\]?\s*(#.*)?$")  # a table header, not an array line


def _inline(line: str, table: str, renamed: dict[str, str]) -> str:
    """Rename keys inside ``table = { … }`` on this line."""
    m = re.match(rf"^(\s*{table}\s*=\s*\{{)(.*)(\}}\s*)$", line)
    if not m:
        return line
    body = m.group(2)
    for old, new in renamed.items():
        body = re.sub(rf"(^\s*|,\s*)\b{old}(\s*=)", rf"\g<1>{new}\g<2>", body)
    return m.group(1) + body + m.group(3)


def migrate(text: str) -> str:
    out, in_task = [], False
    for line in text.split("\n"):
        if ANY_HEADER.match(line):
            in_task = bool(TASK_HEADER.match(line))
        elif in_task:
            key = re.match(r"^(\s*)([a-z_]+)(\s*=)", line)
            if key and key.group(2) in RENAMED:
                line = key.group(1) + RENAMED[key.group(2)] + line[key.end(2) :]
            line = _inline(line, "impulse", RENAMED_IMPULSE)
            line = _inline(line, "patient", RENAMED_PATIENT)
        out.append(line)
    return "\n".join(out)


def main(paths: list[str]) -> int:
    for p in map(pathlib.Path, paths):
        try:
            text = read_text(p, "experiment or suite")  # a regular file of bounded size, UTF-8
        except (ValueError, OSError) as e:
            print(f"migrate_files: error: {e}", file=sys.stderr)
            return 2
        new = migrate(text)
        if new != text:
            p.write_text(new)
            print(f"migrated {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
