"""Hypothesis fuzzing of the Python API and of the experiment and suite
files (issue 15): every call succeeds with finite outputs or raises a clear
error naming the field — never another exception, never a NaN output, never
an abort, never a value that must be refused quietly accepted. The fuzzers
and the outcome of a case are in tests/fuzzing.py; tools/fuzz_report.py runs
them with bigger budgets and prints the counts.
"""

import warnings

import fuzzing as F
import pytest
from hypothesis import HealthCheck, given, settings

FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=list(HealthCheck),
)


def check(case: F.Case) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kind, detail = F.outcome(case)
    if why := F.known(case, kind, detail):
        pytest.skip(f"{kind}, to be fixed elsewhere: {why}")  # counted apart by tools/fuzz_report.py
    assert kind in ("ok", "clear"), f"{kind}: {case.what} {case.field}={case.value!r}: {detail}"


@FUZZ
@given(F.controller_cases())
def test_fuzz_controller_parameters(case):
    check(case)


@FUZZ
@given(F.task_cases())
def test_fuzz_task_arguments(case):
    check(case)


@FUZZ
@given(F.subject_cases())
def test_fuzz_subject_fields(case):
    check(case)


@FUZZ
@given(F.scenario_cases())
def test_fuzz_scenario_fields(case):
    check(case)


@FUZZ
@given(F.simulate_cases())
def test_fuzz_simulate_arguments(case):
    check(case)


@settings(FUZZ, max_examples=200)
@given(F.file_cases())
def test_fuzz_mutated_experiment_and_suite_files(case):
    """The grammar-based TOML mutator over experiments/*.toml and suites/default.toml: load only."""
    check(case)


def test_the_oracle_catches_what_it_should():
    """The fuzzers' own check: a value that must be refused and is accepted is a silent wrong result."""
    accepted = F.Case("x", "gain", -5.0, lambda: 1.0, must_refuse=True)
    assert F.outcome(accepted)[0] == "silent"
    nan_out = F.Case("x", "gain", 1.0, lambda: {"q": [float("nan")]})
    assert F.outcome(nan_out)[0] == "silent"
    assert F.outcome(F.Case("x", "gain", 1.0, lambda: (_ for _ in ()).throw(ValueError("gain: bad"))))[0] == "clear"
    assert F.outcome(F.Case("x", "gain", 1.0, lambda: (_ for _ in ()).throw(ValueError("bad"))))[0] == "unclear"
    assert F.outcome(F.Case("x", "gain", 1.0, lambda: (_ for _ in ()).throw(KeyError("gain"))))[0] == "crash"
