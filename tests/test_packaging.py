"""The package as users install it: dependency ranges in pyproject.toml, the
exact versions of requirements.lock inside them, one version everywhere, the
licence and citation, and the data folders found from anywhere (the wheel
itself is installed and used by tools/wheel_smoke.sh, a CI step)."""

import importlib.util
import pathlib
import re
import tomllib

from conftest import ROOT
from packaging.requirements import Requirement
from packaging.version import Version

import exorehab as ex
from exorehab import resources

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _lock() -> dict[str, Version]:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pins[re.sub(r"[-_.]+", "-", name).lower()] = Version(version)
    return pins


def _requirements(extras=None) -> list[Requirement]:
    project = PYPROJECT["project"]
    groups = project["optional-dependencies"]
    chosen = [r for name, group in groups.items() if extras is None or name in extras for r in group]
    return [Requirement(r) for r in project["dependencies"] + chosen]


def test_dependencies_are_ranges_and_the_lock_pins_each_inside_them():
    for req in _requirements():
        assert not any(s.operator == "==" for s in req.specifier), f"{req}: a range in pyproject, a pin in the lock"
        assert any(s.operator == ">=" for s in req.specifier), f"{req}: no lower bound"
    lock = _lock()  # what make and CI install: the dependencies and the test extra
    for req in _requirements(extras={"test"}):
        name = re.sub(r"[-_.]+", "-", req.name).lower()
        assert name in lock, f"{req.name} is not in requirements.lock (make lock)"
        assert req.specifier.contains(lock[name]), f"the lock's {name} {lock[name]} is outside {req}"


def test_one_version_in_cargo_the_package_and_the_citation():
    cargo = tomllib.loads((ROOT / "Cargo.toml").read_text())["workspace"]["package"]["version"]
    assert ex.__version__ == cargo
    citation = (ROOT / "CITATION.cff").read_text()
    assert re.search(rf'^version: "{re.escape(cargo)}"$', citation, re.M), "CITATION.cff's version"
    assert PYPROJECT["project"]["dynamic"] == ["version"]


def test_the_licence_and_the_citation_name_the_documents():
    assert PYPROJECT["project"]["license"] == {"text": "Apache-2.0"}
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text and "END OF TERMS AND CONDITIONS" in text
    citation = (ROOT / "CITATION.cff").read_text()
    assert "license: Apache-2.0" in citation
    for doi in ("10.1109/ACCESS.2019.2941973", "10.1109/ACCESS.2020.3016726"):  # documents 000 and 001
        assert doi in citation
    assert "Brahmi" in citation and "thesis" in citation  # document 002


def test_the_package_ships_its_type_information():
    pkg = pathlib.Path(ex.__file__).parent
    assert (pkg / "py.typed").is_file() and (pkg / "_core.pyi").is_file()


def test_the_data_folders_are_found_from_any_directory(tmp_path, monkeypatch):
    assert resources.root() == ROOT  # a source checkout: its own folders
    monkeypatch.chdir(tmp_path)
    found = resources.find("experiments/wu2019_table1.toml")
    assert found == ROOT / "experiments" / "wu2019_table1.toml"
    (tmp_path / "experiments").mkdir()
    (tmp_path / "experiments" / "wu2019_table1.toml").write_text("# the user's own")
    assert resources.find("experiments/wu2019_table1.toml") == pathlib.Path("experiments/wu2019_table1.toml")
    assert resources.find("nowhere.toml") == pathlib.Path("nowhere.toml")  # the loader then names it


def test_the_wheel_staging_copies_every_data_folder_with_its_layout(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("stage", ROOT / "tools" / "stage_package_data.py")
    stage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stage)
    assert stage.FOLDERS == resources.FOLDERS
    monkeypatch.setattr(stage, "DATA", tmp_path / "data")
    count = stage.stage()
    for folder in resources.FOLDERS:
        shipped = {p.relative_to(ROOT) for p in (ROOT / folder).rglob("*") if p.suffix in (".toml", ".urdf", ".md")}
        copied = {p.relative_to(tmp_path / "data") for p in (tmp_path / "data" / folder).rglob("*") if p.is_file()}
        assert shipped == copied, folder
    assert count == sum(1 for _ in (tmp_path / "data").rglob("*") if _.is_file())
    # A copied experiment file's relative references resolve inside the copy.
    from exorehab import experiments

    exp = experiments.load(tmp_path / "data" / "experiments" / "wu2019_table1.toml")
    assert exp.controllers
    stage.clean()
    assert not (tmp_path / "data").exists()


def test_ci_builds_and_smoke_tests_the_wheel():
    assert "make wheel-smoke" in (ROOT / ".ci" / "run").read_text()
