"""The typed surface: the extension's stub declares everything it exports,
with the extension's own parameter names; the controllers' stub is current."""

import ast
import inspect

from conftest import ROOT

from exorehab import _core

STUB = ast.parse((ROOT / "python" / "exorehab" / "_core.pyi").read_text())


def _declared(body) -> dict[str, ast.AST]:
    out = {}
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            out[node.name] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out[node.target.id] = node
    return out


def _params(node: ast.FunctionDef) -> list[str]:
    return [a.arg for a in node.args.args + node.args.kwonlyargs if a.arg != "self"]


def _text_params(obj) -> list[str] | None:
    sig = getattr(obj, "__text_signature__", None)
    if sig is None:
        return None
    return [p for p in inspect.signature(obj).parameters if p != "self"]


def test_the_stub_declares_every_name_the_extension_exports():
    declared = _declared(STUB.body)
    exported = {n for n in dir(_core) if not n.startswith("_")}
    assert exported - set(declared) == set(), "add to python/exorehab/_core.pyi"
    for name in exported:
        node = declared[name]
        if isinstance(node, ast.FunctionDef):
            assert _params(node) == _text_params(getattr(_core, name)), name


def test_the_stub_declares_every_method_and_property_of_the_classes():
    declared = _declared(STUB.body)
    for cls in (_core.Robot, _core.PamMuscle):
        members = _declared(declared[cls.__name__].body)
        public = {n for n in vars(cls) if not n.startswith("_")}
        assert public - set(members) == set(), f"{cls.__name__}: add to python/exorehab/_core.pyi"
        for name in public:
            node, obj = members[name], getattr(cls, name)
            expected = _text_params(obj)
            if isinstance(node, ast.FunctionDef) and expected is not None:
                assert _params(node) == expected, f"{cls.__name__}.{name}"


def test_the_controller_stub_and_tables_are_generated_from_the_registry():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_controller_docs", ROOT / "tools" / "make_controller_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.STUB.read_text() == mod.render_stub(), "run: python tools/make_controller_docs.py"
