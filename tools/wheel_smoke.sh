#!/usr/bin/env bash
# Install the built wheel (dist/exorehab-*.whl) into a new virtualenv with no
# Rust toolchain on PATH, and use it as a user would, from an empty folder
# outside the source tree: import it (from site-packages, with its data),
# load every shipped experiment file and the default suite, run a calibrated
# trial, and run the demo. Prints the install time.
# Usage: tools/wheel_smoke.sh [WHEEL]   (make wheel-smoke builds it first)
set -euo pipefail
cd "$(dirname "$0")/.."
src=$(pwd)
wheel=${1:-$(ls -t dist/exorehab-*.whl 2>/dev/null | head -n 1)}
[[ -n "$wheel" && -f "$wheel" ]] || { echo "error: no wheel in dist/ (make wheel)" >&2; exit 1; }
wheel=$(readlink -f "$wheel")
work=$(mktemp -d)  # a fresh folder under $TMPDIR
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/venv"
# No cargo, rustc or maturin: what a user of the wheel has.
export PATH="$work/venv/bin:/usr/local/bin:/usr/bin:/bin"
if command -v cargo >/dev/null; then echo "error: cargo is still on PATH" >&2; exit 1; fi
start=$(date +%s%N)
"$work/venv/bin/python" -m pip install --quiet -r "$src/requirements.lock"
"$work/venv/bin/python" -m pip install --quiet --no-deps "$wheel"
end=$(date +%s%N)
"$work/venv/bin/python" -m pip check
ms=$(( (end - start) / 1000000 ))
printf 'wheel install (its dependencies at the lock'"'"'s versions): %d.%01d s\n' $((ms / 1000)) $(((ms % 1000) / 100))
mkdir "$work/empty" && cd "$work/empty"
"$work/venv/bin/python" - "$src" <<'PY'
import pathlib
import sys

import exorehab as ex
from exorehab import bench, experiments, resources

src = pathlib.Path(sys.argv[1]).resolve()
pkg = pathlib.Path(ex.__file__).resolve().parent
assert "site-packages" in pkg.parts, f"imported from {pkg}, not the installed wheel"
assert src not in pkg.parents, pkg
root = resources.root()
assert pkg in root.parents, f"data from {root}, not the package"
files = sorted(resources.path("experiments").glob("*.toml"))
assert len(files) == len(list((src / "experiments").glob("*.toml"))), "every experiment file is shipped"
for f in files:
    experiments.load(f)
suite = bench.load(resources.path("suites", "default.toml"))
r = ex.robots.ets_marse()
task = ex.tasks.Sinusoid(r, amplitude_rad={"elbow_fe": 0.3}, frequency_hz=0.5, duration_s=1.0)
trial = ex.simulate(r, ex.controllers.CTC(), task, scenario={"calibration": "calibrated"}, seed=0)
assert trial.metrics()["rms_error"] < 0.1
print(f"wheel smoke: exorehab {ex.__version__} from {pkg}; {len(files)} experiment files and the default suite load; a calibrated trial runs")
PY
"$work/venv/bin/exorehab" demo > "$work/demo.log" 2>&1 || { tail -n 40 "$work/demo.log"; echo "error: the demo failed from the wheel" >&2; exit 1; }
tail -n 3 "$work/demo.log"
echo "wheel smoke: the demo ran from the installed wheel"
