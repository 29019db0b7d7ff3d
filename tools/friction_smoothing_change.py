"""What a change of the smoothed Coulomb friction's time constant τ_f changes
in the suite's metrics: the convergence study's runs (default scenario,
document tasks, the first four patients, every controller) with RK4 at
50 kHz, once with the robot's τ_f and once with another, compared as the
study compares a plant configuration with its reference (median and 90th
percentile relative error of ‖e‖_RMS and ‖τ‖_RMS).

    .venv/bin/python tools/friction_smoothing_change.py ets_marse 2e-4

docs/performance.md "Plant rate" quotes its output (ETS-MARSE: τ_f from
0.2 to 1 ms). Printed numbers only.
"""

import sys

import numpy as np

from exorehab import _core, robots
from exorehab import bench as S
from exorehab.perf import convergence as C

if __name__ == "__main__":
    robot, other = sys.argv[1], float(sys.argv[2])
    runs = C.study_runs(S.load("suites/default.toml"), 4, (robot,))
    ref = {robot: ((C.REFERENCE_HZ, "rk4"),)}
    base = C.run_study(runs, configs=ref)
    changed = C.run_study(runs, configs=ref, plant={"friction_time_constant_s": other})
    tau_f = _core.robot_defaults(robots.by_name(robot))["friction_time_constant_s"]
    by_key = {r["key"]: r for r in base}
    head = f"{robot}: {len(runs)} runs, RK4 at {C.REFERENCE_HZ / 1000:g} kHz"
    print(f"{head}, τ_f {other * 1e3:g} ms against {tau_f * 1e3:g} ms")
    for m in C.METRICS:
        errs = [
            abs(r[m] - by_key[r["key"]][m]) / by_key[r["key"]][m]
            for r in changed
            if not (r.get("failed") or r.get("unstable") or by_key[r["key"]].get("failed"))
            and by_key[r["key"]].get(m, 0.0) > 0.0
        ]
        print(f"  {m}: median {100 * np.median(errs):.2f} %, 90th percentile {100 * np.percentile(errs, 90):.2f} %")
