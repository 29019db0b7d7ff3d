"""The safety case (docs/safety.md) is what the hazard analysis gives, and the
analysis is complete: every hazard has a control, every control a test, and
every function and test it names exists."""

import importlib.util
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "safety_case.py"


def _tool():
    spec = importlib.util.spec_from_file_location("safety_case", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_committed_safety_case_is_complete_and_current():
    done = subprocess.run([sys.executable, str(TOOL), "--check"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    text = (ROOT / "docs" / "safety.md").read_text()
    for hid in ("H1", "H2", "H3", "H4", "H5", "H6", "H10", "H11", "H12"):
        assert f"## {hid}:" in text
    # Each Rust safety test's printed figures are there (the fault matrix's per law, the brakes').
    assert "e-stop: safe" in text and "stale link CTC: Stale" in text and "stale link SMCExp: Stale" in text
    assert "brakes on after" in text and "the device's own safe state held the worn arm" in text


def test_an_incomplete_analysis_is_refused_naming_what_is_missing(tmp_path):
    tool = _tool()
    bad = tmp_path / "hazards.toml"
    bad.write_text(
        """
[[hazard]]
id = "X1"
name = "a hazard with no control"
cause = "c"
severity = "serious"
bound = "b"

[[hazard]]
id = "X2"
name = "a control whose test does not exist"
cause = "c"
severity = "grave"
bound = "b"
[[hazard.control]]
code = "crates/core/src/runtime/supervisor.rs::detect"
what = "w"
tests = ["crates/core/tests/safety.rs::no_such_test"]
[[hazard.control]]
code = "crates/core/src/runtime/supervisor.rs::no_such_function"
what = "w"
tests = []
"""
    )
    tool.HAZARDS = bad
    _, problems = tool.load()
    text = "\n".join(problems)
    assert "X1: no risk control" in text
    assert "defines no 'no_such_test'" in text
    assert "defines no 'no_such_function'" in text and "no test verifies it" in text
    assert "severity 'grave'" in text
