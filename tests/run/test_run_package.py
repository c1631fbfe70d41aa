"""twin/run/__init__.py: every exported name resolves to its module's object at its first use, the
type checker's imports name the same things, and importing a submodule does not load the layer."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import twin.run

INIT = Path(twin.run.__file__)


def test_every_exported_name_is_its_modules_object() -> None:
    """Each name of __all__ is the object of the module _HOME names, and unknown names raise."""
    import importlib

    import pytest

    for name, home in twin.run._HOME.items():
        assert getattr(twin.run, name) is getattr(importlib.import_module(home), name)
    assert sorted(twin.run.__all__) == sorted(twin.run._HOME)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        twin.run.nothing  # noqa: B018


def test_the_type_checkers_imports_are_the_exported_names() -> None:
    """The TYPE_CHECKING block imports exactly the names of _HOME, each from its module."""
    tree = ast.parse(INIT.read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If))
    imported = {
        a.name: node.module
        for node in block.body
        if isinstance(node, ast.ImportFrom)
        for a in node.names
    }
    assert imported == twin.run._HOME


def test_importing_one_submodule_leaves_the_rest_of_the_layer_unloaded() -> None:
    """The errors.png helper's module loads neither the loop nor pybullet nor matplotlib."""
    code = (
        "import sys, twin.run.error_figure; "
        "print(sorted(m for m in ('twin.run.loop', 'pybullet', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
