"""The package's layers import downward only (docs/guide.md): every ``paraswarm`` import
of every module, read from its source, goes to its own layer or one below."""

import ast
from pathlib import Path

import pytest

import paraswarm

ROOT = Path(paraswarm.__file__).resolve().parent

#: The layers, lowest first: each top-level module or subpackage of ``paraswarm`` in one.
LAYERS = (
    {"fields", "jsonutil", "codegen", "provenance"},  # plumbing
    {"models", "wind", "settings"},  # the vehicle, the air, the settings tree
    {"sim"},  # the truth simulator
    {"scenario", "planning"},  # what a drop is; the optimal-control problems
    {"control", "coordination"},  # the NMPC and correction; the coordinator and agents
    {"loop"},  # the closed loop
    {"campaign", "report", "analysis", "cli"},  # campaigns, pages, the oracle, the command line
)
#: Within a layer, imports that would go the wrong way.
FORBIDDEN = {("control", "coordination"), ("report", "campaign"), ("report", "analysis")}


def _layer(name: str) -> int:
    for k, members in enumerate(LAYERS):
        if name in members:
            return k
    raise AssertionError(f"paraswarm.{name} is in no layer of tests/test_layers.py: add it to LAYERS")


def _imports(path: Path, root: Path = ROOT) -> set[str]:
    """The top-level ``paraswarm`` names a module of the package at ``root`` imports (the
    package root itself excluded)."""
    parts = path.relative_to(root).with_suffix("").parts
    package = list(parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                target = base + (node.module.split(".") if node.module else [])
                names = [target[0]] if target else [a.name for a in node.names]
            elif node.module and node.module.split(".")[0] == "paraswarm":
                target = node.module.split(".")[1:]
                names = [target[0]] if target else [a.name for a in node.names]
            else:
                continue
        elif isinstance(node, ast.Import):
            names = [a.name.split(".")[1] for a in node.names
                     if a.name.startswith("paraswarm.") and a.name.count(".") >= 1]
        else:
            continue
        out.update(n for n in names if (root / n).is_dir() or (root / f"{n}.py").is_file())
    return out


MODULES = sorted(p for p in ROOT.rglob("*.py") if p.relative_to(ROOT).parts[0] != "__init__.py")


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_a_module_imports_from_its_layer_or_below(path):
    own = path.relative_to(ROOT).with_suffix("").parts[0]
    for name in _imports(path) - {own}:
        assert _layer(name) <= _layer(own), f"{path.relative_to(ROOT)} ({own}) imports {name}, a layer above"
        assert (own, name) not in FORBIDDEN, f"{path.relative_to(ROOT)} ({own}) imports {name}"


def test_the_layers_cover_the_package_and_the_check_sees_upward_imports(tmp_path):
    tops = {p.stem if p.is_file() else p.name for p in ROOT.iterdir()
            if (p.suffix == ".py" and p.name != "__init__.py") or (p.is_dir() and any(p.glob("*.py")))}
    assert tops == set().union(*LAYERS)
    # the parser sees each form of import, on a package tree of its own
    root = tmp_path / "paraswarm"
    for d in ("models", "loop", "report"):
        (root / d).mkdir(parents=True)
        (root / d / "__init__.py").write_text("")
    (root / "cli.py").write_text("")
    probe = root / "models" / "probe.py"
    probe.write_text("from ..loop import coordinated\nfrom paraswarm.cli import main\nimport paraswarm.report.run\n"
                     "from . import params\nimport numpy\nfrom .. import __version__\n")
    assert _imports(probe, root) == {"loop", "cli", "report", "models"}
