"""In a notebook: nothing of exorehab switches matplotlib's backend or goes
through pyplot's global state (the figures of experiments, the leaderboard
and the console's reports are Figure objects), and trials show themselves
compactly."""

import subprocess
import sys

from conftest import ROOT

SCRIPT = """
import matplotlib
matplotlib.use("svg")  # what a notebook's inline backend stands for here
import sys, pathlib
import exorehab as ex
from exorehab import experiments
from exorehab.console import report

out = pathlib.Path(sys.argv[1])
exp = experiments.load(pathlib.Path(sys.argv[2]) / "experiments" / "chen2020_rehab2.toml")
experiments.run(exp, out / "exp", quick=True)
assert list((out / "exp").glob("*.png"))
r = ex.robots.ets_marse()
task = ex.tasks.Sinusoid(r, amplitude_rad={"elbow_fe": 0.2}, frequency_hz=0.5, offset_rad=ex.robots.ETS_MARSE_HOME,
                         duration_s=0.6)
with ex.runtime.Session(r, ex.controllers.CTC(), task, record=out / "s.mcap", limits={"ramp_out_s": 0.1}) as s:
    pass
log = ex.log.read(out / "s.mcap")
assert report.plot_png(log)[:4] == b"\\x89PNG" and report.pdf("t", [("a", "b")], log)[:4] == b"%PDF"
assert report.progress_png([{"at": 0, "metrics": {"range_deg": {"elbow_fe": [80, 100]}}}])[:4] == b"\\x89PNG"
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""


def test_nothing_switches_the_backend_or_imports_pyplot(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path), str(ROOT)], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split()[-2:] == ["svg", "False"], out.stdout


def test_the_bench_report_draws_without_pyplot_too(tmp_path):
    from conftest import nuaa7_suite

    script = """
import matplotlib
matplotlib.use("svg")
import sys, pathlib
from exorehab import bench as S
text = sys.argv[2]
path = pathlib.Path(sys.argv[1]) / "suite.toml"
path.write_text(text)
S.run(S.load(path), pathlib.Path(sys.argv[1]) / "b", workers=1)
assert (pathlib.Path(sys.argv[1]) / "b" / "report.html").read_text().count("data:image/png") == 1
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""
    suite = nuaa7_suite("nb", 0, 2, 0.5) + '[[entries.controllers]]\nname = "PID"\n'
    out = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path), suite], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split()[-2:] == ["svg", "False"], out.stdout


def test_robots_and_experiment_results_show_themselves_compactly(tmp_path):
    import exorehab as ex
    from exorehab import experiments

    r = ex.robots.ets_marse()
    assert repr(r) == "Robot('ets_marse', dof=7, end_effector='handle')"
    html = r._repr_html_()
    assert html.count("<tr>") == 8 and "elbow_fe" in html and "N·m" in html
    exp = experiments.load(ROOT / "experiments" / "chen2020_rehab2.toml")
    res = experiments.run(exp, tmp_path, quick=True)
    assert isinstance(res, dict) and res["claims"]  # still the dict callers read
    text = repr(res)
    assert len(text) < 400 and "FSMC < PID: not enough samples" in text
    assert res._repr_html_().count("<tr>") == 1 + len(exp.claims)
