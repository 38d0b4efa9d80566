"""The package's shape: the stubs name every public attribute of the compiled classes and nothing else, every
public item has a docstring, the exceptions form the documented hierarchy."""

import ast
import pathlib

import armctl

STUB = pathlib.Path(armctl.__file__).with_name("_armctl.pyi")


def stub_members():
    tree = ast.parse(STUB.read_text())
    out = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            out[node.name] = {
                n.name for n in node.body if isinstance(n, ast.FunctionDef) and not n.name.startswith("__")
            }
        elif isinstance(node, ast.FunctionDef):
            out[node.name] = None
    return out


def test_stubs_match_the_module():
    stubs = stub_members()
    for cls in (armctl.Model, armctl.Scenario, armctl.Run):
        public = {n for n in dir(cls) if not n.startswith("__")}
        assert public == stubs[cls.__name__], cls.__name__
    assert "certify" in stubs
    assert (STUB.parent / "py.typed").exists()


def test_every_public_item_is_documented():
    for cls in (armctl.Model, armctl.Scenario, armctl.Run):
        for name in dir(cls):
            if name.startswith("_") and name != "_repr_html_":
                continue
            doc = getattr(cls, name).__doc__
            assert doc and len(doc.strip()) > 10, f"{cls.__name__}.{name}"
    assert "certify --json" in armctl.certify.__doc__


def test_exception_hierarchy():
    e = armctl.errors
    assert issubclass(e.ScenarioError, ValueError) and issubclass(e.ScenarioError, e.ArmctlError)
    assert issubclass(e.UrdfError, e.ModelError) and issubclass(e.ModelError, ValueError)
    assert issubclass(e.DivergedError, RuntimeError) and issubclass(e.InternalError, e.ArmctlError)
    assert issubclass(e.OutputError, OSError) and issubclass(e.ShapeError, ValueError)
