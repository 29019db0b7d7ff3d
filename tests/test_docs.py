"""Generated documentation is current."""

import importlib.util

from conftest import ROOT


def test_the_api_reference_is_generated_from_the_current_docstrings():
    spec = importlib.util.spec_from_file_location("make_api_docs", ROOT / "tools" / "make_api_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (ROOT / "docs" / "api.md").read_text() == mod.render(), "run: python tools/make_api_docs.py"
