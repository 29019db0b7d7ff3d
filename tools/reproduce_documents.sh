#!/usr/bin/env bash
# The documents' reproductions from scratch, in the order their fairness needs:
#   1. calibrate each robot's plant to one baseline's published cells
#      (models/ROBOT.calibration.toml; exorehab calibrate, see exorehab/calibration.py);
#   2. tune every compared controller by the one rule on the calibrated plant
#      (tuned/experiments/*.toml; exorehab tune all --experiment, see exorehab/tune/experiment.py);
#   3. run every experiment file in full (out/EXPERIMENT/: report.md, metrics.csv, verdicts.csv, figures).
# Step 1 runs each baseline at the gains its file references; the committed files are two passes of
# all three steps after documents 000 and 001's baselines were tuned on the as-published plant
# (docs/experiments.md, "A plant calibrated to each document", says how far the passes agree).
# Usage: tools/reproduce_documents.sh [calibrate] [tune] [run]   (default: all three); JOBS=2 in parallel.
set -euo pipefail
cd "$(dirname "$0")/.."
EX=${EX:-.venv/bin/exorehab}
JOBS=${JOBS:-2}
CAL_TRIALS=${CAL_TRIALS:-40}
TUNE_TRIALS=${TUNE_TRIALS:-30}
SEED=${SEED:-0}
steps=${*:-calibrate tune run}
# The files whose controllers are tuned; the others take these files' tuned gains by reference.
TUNED="wu2019_table1 chen2020_rehab1 brahmi2019_ch3 brahmi2019_ch4 brahmi2019_table5_5 brahmi2019_table6_4"
for step in $steps; do
  case $step in
    calibrate)
      printf '%s\n' nuaa7 pam4 ets_marse |
        xargs -P "$JOBS" -I{} "$EX" calibrate {} --trials "$CAL_TRIALS" --seed "$SEED" ;;
    tune)
      printf '%s\n' $TUNED |
        xargs -P "$JOBS" -I{} "$EX" tune all --experiment experiments/{}.toml --trials "$TUNE_TRIALS" \
          --seed "$SEED" --force ;;
    run)
      ls experiments/*.toml | xargs -P "$JOBS" -I{} sh -c '"$0" run "$1" --out "out/$(basename "$1" .toml)"' \
        "$EX" {} ;;
    *) echo "unknown step $step (calibrate, tune, run)" >&2; exit 2 ;;
  esac
done
