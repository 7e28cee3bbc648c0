"""The layering of the packages, checked over the import graph of the sources.

Every ``import`` and ``from ... import`` statement of every module (function-level ones
included) is read with :mod:`ast`; the contracts:

- ``sim_plant`` and ``protocols`` import nothing of the project but themselves;
- ``firmware_py`` imports only ``protocols`` (and itself);
- the modes (``hil_bridge.modes.*``) do not import each other;
- only the commands (``hil_bridge.commands.*``) import the modes.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("firmware_py", "sim_plant", "protocols", "hil_bridge")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Absolute names of the project modules ``path`` imports."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                prefix = ".".join(base)
                target = f"{prefix}.{node.module}" if node.module else prefix
            else:
                target = node.module or ""
            names.add(target)
            # ``from hil_bridge import modes`` / ``from hil_bridge.modes import lockstep``
            names.update(f"{target}.{alias.name}" for alias in node.names)
    return {n for n in names if n.split(".")[0] in PACKAGES}


GRAPH: dict[str, set[str]] = {
    _module_name(p): _imports(p) for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))
}


def _offenders(source_prefix: str, allowed: tuple[str, ...]) -> list[str]:
    bad = []
    for module, imported in GRAPH.items():
        if module != source_prefix and not module.startswith(source_prefix + "."):
            continue
        for name in sorted(imported):
            if not name.startswith(allowed):
                bad.append(f"{module} imports {name}")
    return bad


def test_the_graph_covers_every_package() -> None:
    assert {m.split(".")[0] for m in GRAPH} == set(PACKAGES)
    assert "hil_bridge.modes.lockstep" in GRAPH
    assert any(n.startswith("hil_bridge.") for n in GRAPH["hil_bridge.modes.lockstep"])


@pytest.mark.parametrize(
    ("package", "allowed"),
    [
        ("sim_plant", ("sim_plant",)),
        ("protocols", ("protocols",)),
        ("firmware_py", ("firmware_py", "protocols")),
    ],
)
def test_lower_layers_import_only_what_they_may(package: str, allowed: tuple[str, ...]) -> None:
    assert _offenders(package, allowed) == []


def test_no_mode_imports_another() -> None:
    modes = [m for m in GRAPH if m.startswith("hil_bridge.modes.")]
    assert {
        "hil_bridge.modes.inprocess",
        "hil_bridge.modes.lockstep",
        "hil_bridge.modes.realtime",
    } <= set(modes)
    bad = [
        f"{m} imports {n}"
        for m in modes
        for n in GRAPH[m]
        if n.startswith("hil_bridge.modes.") and not m.startswith(n) and n != m
    ]
    assert bad == []


def test_only_commands_import_the_modes() -> None:
    bad = [
        f"{m} imports {n}"
        for m, imported in GRAPH.items()
        if not m.startswith(("hil_bridge.commands", "hil_bridge.modes"))
        for n in imported
        if n == "hil_bridge.modes" or n.startswith("hil_bridge.modes.")
    ]
    assert bad == []


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    """The graph builder resolves relative and function-level imports (the test can fail)."""
    pkg = ROOT / "sim_plant"
    sample = pkg / "plant.py"
    assert "sim_plant.dynamics" in _imports(sample)
    src = "def f():\n    from hil_bridge.modes import lockstep\n    from . import x\n"
    probe = pkg / "_layering_probe.py"
    try:
        probe.write_text(src, encoding="utf-8")
        found = _imports(probe)
    finally:
        probe.unlink()
    assert "hil_bridge.modes.lockstep" in found and "sim_plant.x" in found
