#!/usr/bin/env bash
# Regenerate requirements.lock: the exact versions that pyproject.toml's ranges
# (with the test extra) resolve to, in a throwaway virtualenv (pip's resolver,
# --dry-run: nothing is installed, the extension is not built). The current lock
# constrains the resolution, so a new dependency is added without moving the
# others; UPGRADE=1 resolves everything afresh (then run the tests).
set -euo pipefail
cd "$(dirname "$0")/.."
work=$(mktemp -d)  # a fresh folder under $TMPDIR
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade "pip>=24"
constraints=()
if [[ -f requirements.lock && -z "${UPGRADE:-}" ]]; then constraints=(-c requirements.lock); fi
"$work/venv/bin/python" -m pip install --quiet --dry-run --ignore-installed --report "$work/report.json" \
  "${constraints[@]}" ".[test]"
"$work/venv/bin/python" - "$work/report.json" > requirements.lock.tmp <<'PY'
import json
import sys

report = json.load(open(sys.argv[1]))
pins = sorted(
    (i["metadata"]["name"].lower(), i["metadata"]["version"])
    for i in report["install"]
    if i["metadata"]["name"].lower() != "exorehab"
)
print("# Exact versions of every dependency (pyproject.toml's ranges, test extra included), resolved by")
print("# tools/make_lock.sh (make lock). make install and CI install these, then the package with --no-deps.")
for name, version in pins:
    print(f"{name}=={version}")
PY
mv requirements.lock.tmp requirements.lock
echo "requirements.lock: $(grep -vc '^#' requirements.lock) packages"
