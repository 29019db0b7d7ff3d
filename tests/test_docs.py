"""Generated documentation is current."""

import importlib.util

from conftest import ROOT


def test_the_api_reference_is_generated_from_the_current_docstrings():
    spec = importlib.util.spec_from_file_location("make_api_docs", ROOT / "tools" / "make_api_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (ROOT / "docs" / "api.md").read_text() == mod.render(), "run: python tools/make_api_docs.py"


def _tool(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_tuned_gains_table_is_generated_from_the_tuned_files():
    mod = _tool("make_tuned_readme")
    current = (ROOT / "tuned" / "README.md").read_text()
    assert current == mod.render(current), "run: python tools/make_tuned_readme.py"


def test_the_default_suite_lists_every_tuned_set_with_its_gains():
    from exorehab import bench as S

    suite = S.load(ROOT / "suites" / "default.toml")
    listed = {(e.robot, c.key): c for e in suite.entries for c in e.controllers}
    for name, entry, study in _tool("make_tuned_readme").studies():
        c = listed.get((study["robot"], entry["label"]))
        assert c is not None, f"suites/default.toml does not list tuned/{name}"
        assert c.name == study["controller"] and c.params == entry["params"]


def test_the_controller_tables_are_generated_from_the_registry():
    mod = _tool("make_controller_docs")
    current = mod.DOC.read_text()
    assert current == mod.updated(current), "run: python tools/make_controller_docs.py"


def test_the_documentation_site_builds_with_warnings_as_errors(tmp_path):
    """MkDocs with mkdocstrings: every page, every link and anchor between them, and the API
    reference rendered from the docstrings (make docs; CI runs it too)."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("mass_matrix", "Simulator", "to_dataframe", "JointTrackingEnv", "simulate"):
        assert name in api, name
