"""No module imports upward: ground floor < math < training < orchestration.

Every import in the package (module level or inside a function) is parsed with ``ast`` and
each module's layer compared with the layer of what it imports. Same-layer imports are fine
(``data`` uses ``kinematics``). A lower layer that names a higher module in a string (an
``importlib`` alias) counts as an import too, unless it is one of the listed compatibility
aliases.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import motionlatent

PACKAGE = Path(motionlatent.__file__).parent

#: Layer of each top-level module or package of motionlatent (0 is the ground floor).
LAYERS = {
    "_io": 0, "_checks": 0, "_version": 0, "_paths": 0, "threads": 0, "devices": 0,
    "gplvm": 1, "dmp": 1, "kinematics": 1, "data": 1, "registration": 1,
    "training": 2, "export": 2,
    "evaluation": 3, "pipeline": 3, "plotting": 3, "paper": 3, "experiments": 3, "cli": 3,
    "generation": 3, "animation": 3, "viewer": 3,
    "__init__": 4, "__main__": 4,
}
NAMES = {0: "ground floor", 1: "math", 2: "training", 3: "orchestration", 4: "package root"}

#: Deliberate, lazy (PEP 562) aliases of old public names that now live higher up.
COMPAT_ALIASES = {
    ("gplvm.metrics", "evaluation.errors"),
    ("gplvm.metrics", "evaluation.topology"),
}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        out.append((".".join(parts), path))
    return out


def _layer(module: str) -> int:
    return LAYERS[module.split(".")[0]]


def _imports(module: str, path: Path) -> list[tuple[str, int, bool]]:
    """``(imported motionlatent module, line, is_string)`` for every reference in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno, False) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(["motionlatent", *package[:len(package) - node.level + 1]])
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module or ""
            if name == "motionlatent":  # from motionlatent import threads, gplvm, ...
                found += [(f"motionlatent.{a.name}", node.lineno, False) for a in node.names]
            else:
                found.append((name, node.lineno, False))
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
              and node.value.startswith("motionlatent.") and " " not in node.value):
            found.append((node.value, node.lineno, True))
    return [(name.removeprefix("motionlatent."), line, is_string) for name, line, is_string
            in found if name.startswith("motionlatent.") and name.split(".")[1] in LAYERS]


def test_every_module_has_a_layer():
    assert {m.split(".")[0] for m, _ in _modules()} <= set(LAYERS)


@pytest.mark.parametrize("module, path", _modules(), ids=lambda v: str(v))
def test_no_module_imports_upward(module, path):
    own = _layer(module)
    upward = []
    for target, line, is_string in _imports(module, path):
        if _layer(target) <= own:
            continue
        if is_string and (module, ".".join(target.split(".")[:2])) in COMPAT_ALIASES:
            continue
        if is_string and target.split(".")[-1][:1].isupper():
            continue  # a config ``_target_`` naming a class, not an import
        upward.append(f"line {line}: {target} ({NAMES[_layer(target)]})")
    assert not upward, f"{module} ({NAMES[own]}) imports upward: {upward}"


def test_hydra_only_in_cli():
    for module, path in _modules():
        if module.split(".")[0] == "cli":
            continue
        tree = ast.parse(path.read_text())
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not [n for n in names if n.split(".")[0] in ("hydra", "omegaconf")], module


def test_the_checker_sees_an_upward_import(tmp_path):
    """The parser finds module-level, function-level and relative imports."""
    path = tmp_path / "probe.py"
    path.write_text("from motionlatent.pipeline import run_grid\n"
                    "def f():\n    from ..training import fit_gplvm\n")
    found = {name for name, _, _ in _imports("gplvm.probe", path)}
    assert found == {"pipeline", "training"}
