"""What document 000's F/T sensors give its two laws: Tables 1 and 3 on the
document's subject S1, each law at its file's (tuned) gains on the calibrated
plant, with the cuff's and the handle's sensors fitted (as the document's
robot has them) and without (``force_sensor = false``: the arm's weight an
unknown load). Prints one row per (file, law, sensors) with the file's
metrics per joint; docs/simulation.md ("Cuff sensors") quotes it.

Usage: .venv/bin/python tools/cuff_effect.py [--subject S1] [--seed 0]
"""

from __future__ import annotations

import argparse
import pathlib

from exorehab import controllers, experiments, metrics, robots
from exorehab.experiments.run import controller_trial, trial_scenario
from exorehab.simulation import simulate

ROOT = pathlib.Path(__file__).resolve().parents[1]
FILES = {
    "wu2019_table1": ("mae_deg", "maxe_deg"),
    "wu2019_table3": ("rise_time", "overshoot_pct", "impulse_deviation_pct"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subject", default="S1")
    ap.add_argument("--seed", type=int, default=None, help="default: the file's")
    args = ap.parse_args()
    print("| file | law | F/T sensors | metrics |")
    print("|---|---|---|---|")
    for name, wanted in FILES.items():
        exp = experiments.load(ROOT / "experiments" / f"{name}.toml")
        robot = robots.by_name(exp.robot)
        subject = dict(exp.own_subjects())[args.subject]
        for spec in exp.tasks:
            task = spec.build(robot)
            for cs in exp.controllers:
                for fitted in (True, False):
                    scen = trial_scenario({**exp.scenario, "force_sensor": fitted}, spec, robot, task)
                    cspec, ctask, active = controller_trial(robot, spec, cs, task)
                    trial = simulate(
                        robot,
                        controllers.by_name(cs.name, **cs.params),
                        ctask,
                        subject=subject,
                        scenario=scen,
                        seed=exp.seed if args.seed is None else args.seed,
                        **active,
                    )
                    rows = metrics.trial_metrics(exp, cspec, ctask, trial, robot)
                    cells = [f"{j} {m} {v:.3g}" for j, m, v in rows if m in wanted and j != "all"]
                    print(f"| {name}:{spec.name} | {cs.key} | {'yes' if fitted else 'no'} | {', '.join(cells)} |")


if __name__ == "__main__":
    main()
