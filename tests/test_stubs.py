"""The type stubs describe the built module: every public name of ramf._core is in
_core.pyi with the same members, and nothing in the stub is missing from the module."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import ramf
from ramf import _core

STUB = Path(ramf.__file__).with_name("_core.pyi")


def stub_names() -> dict[str, set[str]]:
    tree = ast.parse(STUB.read_text())
    names: dict[str, set[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            names[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)} - {
                "__init__"
            }
        elif isinstance(node, ast.FunctionDef):
            names[node.name] = set()
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = set()
    return names


def module_names() -> dict[str, set[str]]:
    names: dict[str, set[str]] = {}
    for name, obj in vars(_core).items():
        if name.startswith("_") and name != "__version__":
            continue
        if inspect.isclass(obj):
            names[name] = {m for m in vars(obj) if not m.startswith("_")}
        else:
            names[name] = set()
    return names


def test_stub_matches_module():
    stub, mod = stub_names(), module_names()
    assert set(stub) == set(mod)
    for name in mod:
        assert stub[name] == mod[name], name


def test_public_names_have_docstrings():
    for name in ramf.__all__:
        obj = getattr(ramf, name)
        if callable(obj):
            assert (obj.__doc__ or "").strip(), name
