"""The package layout is the pipeline: no module imports from a layer above its own.

Layers, lowest first (each subpackage's ``__init__`` docstring says the same):
``lti`` (0) < ``robust``, ``timedomain``, ``moo`` (1, independent of one another) <
``plants`` (2) < ``pipeline`` (3) < the top level: ``jaxmode/__init__.py`` and ``cli.py`` (4);
``_version`` (a string) is readable from everywhere.
A module may import its own layer and any lower one; siblings of one rank may not import each
other. The check walks every ``import`` of every module (function-level imports included).
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "jaxmode"
# _version holds a string only: every layer may read it
RANK = {
    "_version": -1,
    "lti": 0,
    "robust": 1,
    "timedomain": 1,
    "moo": 1,
    "plants": 2,
    "pipeline": 3,
}
TOP = 4


def _layer(parts: tuple[str, ...]) -> str:
    """The layer of a module given as its dotted parts below ``jaxmode``."""
    return parts[0] if parts and parts[0] in RANK else "<top>"


def _rank(layer: str) -> int:
    return RANK.get(layer, TOP)


def layer_violations(package: Path) -> list[str]:
    """Every import in ``package`` that reaches a layer above (or beside) its module's own.

    Returns lines ``"path:line: <layer> imports <target> (<layer>)"``; empty when clean."""
    bad = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).with_suffix("").parts
        is_init = rel[-1] == "__init__"
        mod = rel[:-1] if is_init else rel  # dotted parts below jaxmode
        pkg = mod if is_init else mod[:-1]  # the package the module lives in
        here = _layer(mod)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg[: len(pkg) - (node.level - 1)]
                    tail = tuple(node.module.split(".")) if node.module else ()
                    if node.module is None:
                        targets = [base + (a.name,) for a in node.names]
                    else:
                        targets = [base + tail]
                elif node.module and node.module.split(".")[0] == package.name:
                    tail = tuple(node.module.split(".")[1:])
                    targets = [tail + (a.name,) for a in node.names] if not tail else [tail]
            elif isinstance(node, ast.Import):
                targets = [
                    tuple(a.name.split(".")[1:])
                    for a in node.names
                    if a.name.split(".")[0] == package.name
                ]
            for t in targets:
                there = _layer(t)
                if there == here:
                    continue
                if _rank(there) >= _rank(here):
                    bad.append(
                        f"{path.relative_to(package.parent)}:{node.lineno}: {here} imports "
                        f"{'.'.join((package.name,) + t)} ({there})"
                    )
    return bad


def test_no_module_imports_an_upper_layer():
    assert layer_violations(PACKAGE) == []


def test_every_layer_exists_and_says_what_it_may_import():
    for layer in [name for name in RANK if not name.startswith("_")]:
        init = PACKAGE / layer / "__init__.py"
        assert init.is_file(), layer
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and "May import" in doc, layer


@pytest.mark.parametrize(
    ("where", "source", "expected"),
    [
        # a lower layer importing an upper one, relative, absolute and inside a function
        ("lti/_x.py", "from ..robust._nugap import nugap\n", "lti imports jaxmode.robust._nugap"),
        ("lti/_x.py", "import jaxmode.pipeline._problem\n", "imports jaxmode.pipeline._problem"),
        ("moo/_x.py", "def f():\n    from ..plants import uuv\n", "moo imports jaxmode.plants"),
        # siblings of one rank do not import each other
        ("robust/_x.py", "from ..timedomain import _simulate\n", "robust imports"),
        ("pipeline/_x.py", "from .. import cli\n", "pipeline imports jaxmode.cli (<top>)"),
    ],
)
def test_the_check_catches_an_upward_import(tmp_path, where, source, expected):
    pkg = tmp_path / "jaxmode"
    for layer in [name for name in RANK if not name.startswith("_")]:
        (pkg / layer).mkdir(parents=True)
        (pkg / layer / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("from .pipeline import _x\n")  # top may import anything
    (pkg / where).write_text(source)
    (bad,) = layer_violations(pkg)
    assert expected in bad


def test_downward_imports_pass(tmp_path):
    pkg = tmp_path / "jaxmode"
    for layer in [name for name in RANK if not name.startswith("_")]:
        (pkg / layer).mkdir(parents=True)
        (pkg / layer / "__init__.py").write_text("")
    (pkg / "pipeline" / "_x.py").write_text(
        "from ..lti import _ss\nfrom ..plants import uuv\nfrom . import _y\n"
    )
    (pkg / "robust" / "_y.py").write_text("from ..lti._ss import SS\nfrom ._z import w\n")
    assert layer_violations(pkg) == []
