"""Every 10th run of the default suite in this process: wall and CPU time.

Two checkouts compared side by side, one core each at the same time (this
machine's speed drifts within the hour, so only simultaneous runs compare);
this checkout runs back to back while OLD runs once, and the ratio is OLD's
time over the mean of this checkout's:

    (cd OLD && PYTHONPATH=OLD/python /path/to/.venv/bin/python tools/run_sample.py before) &
    for i in 1 2 3 4; do .venv/bin/python tools/run_sample.py after; done; wait

The whole suite the same way: tools/side_by_side.sh.
"""

import resource
import sys
import time

from exorehab import bench as S
from exorehab.bench.run import execute, plan

if __name__ == "__main__":
    spec = S.load("suites/default.toml")
    runs = plan(spec)[::10]
    start = time.perf_counter()
    for r in runs:
        execute(r)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    label = sys.argv[1] if len(sys.argv) > 1 else "this checkout"
    print(f"{label}: {len(runs)} runs, wall {time.perf_counter() - start:.1f} s, cpu {ru.ru_utime + ru.ru_stime:.1f} s")
