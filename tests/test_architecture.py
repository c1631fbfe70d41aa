"""The house of design.md §13: layers, no import circles, no simulator below the plant, public
names only across packages, and nothing that cites a document outside the repository."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("twin", "planner")


def _graph() -> grimp.ImportGraph:
    return grimp.build_graph(*PACKAGES)


def _cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), i.e. import circles."""
    modules = sorted(graph.modules)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.find_modules_directly_imported_by(v)):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            # A package's __init__ re-exporting its modules is not a circle between modules.
            real = [m for m in comp if not _is_package(m)]
            if len(real) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for m in modules:
        if m not in index:
            visit(m)
    return out


def _is_package(module: str) -> bool:
    return (ROOT / Path(*module.split(".")) / "__init__.py").exists()


def test_no_import_circle_among_the_modules() -> None:
    """No two modules of twin/ or planner/ import each other, even through others or in functions."""
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_a_circle(tmp_path: Path) -> None:
    """The circle check is not vacuous: two modules that import each other are reported."""
    pkg = tmp_path / "circ"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from circ import b\n")
    (pkg / "b.py").write_text("import circ.a\n")
    sys.path.insert(0, str(tmp_path))
    try:
        graph = grimp.build_graph("circ", cache_dir=None)
    finally:
        sys.path.remove(str(tmp_path))
    assert any({"circ.a", "circ.b"} <= set(c) for c in _cycles(graph))


def test_control_loads_neither_pybullet_nor_viser() -> None:
    """Importing twin.control and every module in it leaves pybullet and viser unloaded."""
    modules = sorted(m for m in _graph().modules if m.startswith("twin.control"))
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "print(sorted(k for k in sys.modules if k.split('.')[0] in ('pybullet', 'viser')))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert len(modules) > 5 and r.stdout.strip() == "[]"


ALLOWED_PRIVATE = {
    # numpy's LAPACK ufuncs without np.linalg's wrapping (twin/model/lapack.py says why); scipy's
    # public bindings take over where a numpy lacks them.
    "twin.model.lapack: from numpy.linalg import _umath_linalg",
    # viser's message buffer, whose push raises into our threads now and then; the guard wraps it
    # (twin/web/viser_threads.py says why).
    "twin.web.viser_threads: from viser.infra import _async_message_buffer",
}
"""The private names taken from other packages, on purpose."""


def test_no_private_name_is_imported_from_another_package() -> None:
    """``from pkg.mod import _name`` happens only inside pkg (private names stay private), but
    for the listed exceptions."""
    bad = []
    for path in [*ROOT.glob("twin/**/*.py"), *ROOT.glob("planner/**/*.py"), ROOT / "app.py"]:
        here = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                pkg = node.module.rsplit(".", 1)[0]
                for alias in node.names:
                    if alias.name.startswith("_") and not here.startswith(pkg + "."):
                        bad.append(f"{here}: from {node.module} import {alias.name}")
    assert [b for b in bad if b not in ALLOWED_PRIVATE] == []


def test_nothing_cites_a_document_outside_the_repository() -> None:
    """No tracked file mentions SPEC, STYLE.md, ECOSYSTEM.md or ../shared; design.md is cited."""
    files = subprocess.run(
        ["git", "ls-files"], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout.split()
    pattern = re.compile(r"\bSPEC\b|SPEC ?\d|STYLE\.md|ECOSYSTEM\.md|\.\./shared")
    hits = []
    for f in files:
        p = ROOT / f
        if p.suffix in {".py", ".md", ".toml", ".txt", ".cfg", ""} and p.is_file():
            for i, line in enumerate(p.read_text(errors="ignore").splitlines(), start=1):
                if pattern.search(line) and f != "tests/test_architecture.py":
                    hits.append(f"{f}:{i}: {line.strip()[:80]}")
    assert hits == []
    cited = sum(
        "design.md §" in (ROOT / f).read_text(errors="ignore") for f in files if f.endswith(".py")
    )
    assert cited >= 10


def test_the_readme_layout_names_every_package() -> None:
    """README's Layout section lists every sub-package of twin/, and each folder it names exists."""
    text = (ROOT / "README.md").read_text()
    layout = text[text.index("## Layout") :]
    block = layout[layout.index("```") + 3 : layout.index("```", layout.index("```") + 3)]
    named = set(re.findall(r"^\s*([a-z_]+/(?:[a-z_]+/)?)", block, flags=re.M))
    subpackages = {f"{p.parent.name}/" for p in (ROOT / "twin").glob("*/__init__.py")}
    assert subpackages <= {n.split("/")[-2] + "/" for n in named}, named
    for n in named:
        assert (ROOT / n).is_dir() or (ROOT / "twin" / n).is_dir(), n
