"""One suite task and controller at several plant rates: each patient's
‖e‖_RMS, to tell a truncation error (converging as the rate rises) from a
run's own sensitivity (values that jump between rates however fine).

    .venv/bin/python tools/rate_sweep.py held_out_cartesian_hik BITDE-R [patients]

docs/performance.md ("Plant rate") quotes it for BITDE-R. Printed numbers only.
"""

import copy
import sys

import numpy as np

from exorehab import bench as S
from exorehab.bench.run import execute, plan

RATES = (2000.0, 4000.0, 10000.0, 20000.0, 50000.0)

if __name__ == "__main__":
    task, controller = sys.argv[1], sys.argv[2]
    patients = int(sys.argv[3]) if len(sys.argv) > 3 else 6
    runs = [r for r in plan(S.load("suites/default.toml")) if r["key"][1] == task and r["key"][4] == controller]
    if not runs:
        sys.exit(f"no run of the default suite has task {task!r} and controller {controller!r}")
    runs = runs[:patients]
    print(f"{task}, {controller}: ‖e‖_RMS (rad) of patients {[r['key'][2] for r in runs]}, RK4")
    for rate in RATES:
        values = []
        for r in runs:
            rr = copy.deepcopy(r)
            rr["scenario"]["plant_rate_hz"] = rate
            rr["scenario"]["plant_integrator"] = "rk4"
            _, rows, _ = execute(rr)
            values.append(next(v for j, m, v in rows if j == "all" and m == "rms_error"))
        print(f"  {rate / 1000:g} kHz: {np.round(values, 4).tolist()}, mean {np.mean(values):.4f}")
