"""The package's layers (docs/architecture.md): every import of quietpaw runs down, and no two parts import
each other.

Every module is parsed (imports inside functions and under `if TYPE_CHECKING` count as much as those at
the top) and mapped to its part: a subpackage (`quietpaw.sim`), or for a module at the top of the package
its own name (`quietpaw.config`). An import of a part in a higher layer, or a cycle between parts, fails
naming the file, the line and the arrow.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "quietpaw"

# Bottom to top; a part may import its own layer and the layers below it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("config", "errors", "outputs", "plotting", "validate"),  # typed configs, one-line errors, safe outputs
    ("robots",),  # the robot's own facts
    ("sim",),  # MuJoCo physics
    ("task",),  # the Go2 environment: commands, rewards, the noise cost
    ("audio",),  # footstep sound and its level
    ("policy",),  # the policy model: training config, methods, networks, checkpoints, loading
    ("evaluation",),  # rollouts on the grid, the probe, the report
    ("deploy",),  # export, contract, sim2sim, the robot bridge
    ("demo",),  # the viewer, clips, the demo's results
    ("learn",),  # the training loop: runner, trainer, PPO-Lagrangian, storage, loggers, videos, curves
    ("sweep",),  # the paper's grid of runs
    ("api", "__init__"),  # quietpaw.train / evaluate / export (the package's lazy names)
    ("cli",),  # the command line
)
LAYER = {part: i for i, parts in enumerate(LAYERS) for part in parts}


def part_of(module: str) -> str:
    """'quietpaw.sim.go2' -> 'sim'; 'quietpaw.config' -> 'config'; 'quietpaw' -> '__init__'."""
    names = module.split(".")
    return names[1] if len(names) > 1 else "__init__"


def module_name(path: Path, root: Path) -> str:
    names = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(names[:-1] if names[-1] == "__init__" else names)


def imported(node: ast.Import | ast.ImportFrom, module: str, is_package: bool, root: Path) -> list[str]:
    """The quietpaw modules an import statement loads (`from P import M` loads P.M when M is a module)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level:  # relative: from the module's own package upwards
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[:len(base) - node.level + 1]
        source = ".".join(base + ([node.module] if node.module else []))
    else:
        source = node.module or ""
    targets = []
    for alias in node.names:
        sub = root.parent.joinpath(*f"{source}.{alias.name}".split("."))
        targets.append(f"{source}.{alias.name}" if sub.is_dir() or sub.with_suffix(".py").is_file() else source)
    return targets


def arrows(root: Path = PACKAGE) -> list[tuple[str, int, str, str, str]]:
    """Every import between two parts: (file, line, imported module, from part, to part)."""
    found = []
    for path in sorted(root.rglob("*.py")):
        module = module_name(path, root)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for target in imported(node, module, path.name == "__init__.py", root):
                    if target.split(".")[0] == root.name and part_of(target) != part_of(module):
                        found.append((str(path.relative_to(root.parent)), node.lineno, target, part_of(module),
                                      part_of(target)))
    return found


def layering_problems(root: Path = PACKAGE) -> list[str]:
    """One line per import that runs up or reaches a part in no layer, and per cycle between parts."""
    found = arrows(root)
    parts = {part_of(module_name(p, root)) for p in root.rglob("*.py")} | {a[4] for a in found}
    problems = [f"quietpaw.{part} is in no layer of tests/test_layering.py LAYERS" for part in sorted(parts)
                if part not in LAYER]
    for file, line, target, src, dst in found:
        if src in LAYER and dst in LAYER and LAYER[dst] > LAYER[src]:
            problems.append(f"{file}:{line}: import {target} runs up: {src} (layer {LAYER[src]}) -> {dst} "
                            f"(layer {LAYER[dst]})")
    where: dict[tuple[str, str], str] = {}
    for file, line, _, src, dst in found:
        where.setdefault((src, dst), f"{file}:{line}")
    problems += [f"cycle {' -> '.join(cycle)}: " + ", ".join(where[a, b] for a, b in zip(cycle, cycle[1:]))
                 for cycle in cycles(set(where))]
    return problems


def cycles(edges: set[tuple[str, str]]) -> list[list[str]]:
    """The cycles a depth-first walk over the parts meets (each as [a, b, ..., a]); none in a graph without one."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
    found, seen = [], set()
    for start in sorted(graph):
        if start in seen:
            continue
        stack, path = [(start, iter(sorted(graph.get(start, ()))))], [start]
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                stack.pop()
                path.pop()
                seen.add(node)
            elif child in path:
                found.append(path[path.index(child):] + [child])
                seen.update(path)
            elif child not in seen:
                stack.append((child, iter(sorted(graph.get(child, ())))))
                path.append(child)
    return found


def test_every_import_runs_down_and_no_parts_import_each_other():
    problems = layering_problems()
    assert not problems, "\n".join(problems)


def test_an_upward_import_in_a_function_and_a_cycle_are_named_with_their_file_and_line(tmp_path):
    """The check itself: a lazy import from sim up to cli, one under TYPE_CHECKING, a relative one, and two
    top-level modules that import each other."""
    root = tmp_path / "quietpaw"
    (root / "sim").mkdir(parents=True)
    (root / "cli").mkdir()
    for init in (root / "__init__.py", root / "sim" / "__init__.py", root / "cli" / "__init__.py"):
        init.write_text("")
    (root / "cli" / "main.py").write_text("from quietpaw.sim import engine\n")
    (root / "sim" / "engine.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from quietpaw.cli.main import x\n"
        "def run():\n"
        "    from ..cli import main\n")
    (root / "config.py").write_text("import quietpaw.outputs\n")
    (root / "outputs.py").write_text("from quietpaw import config\n")
    assert layering_problems(root) == [
        "quietpaw/sim/engine.py:3: import quietpaw.cli.main runs up: sim (layer 2) -> cli (layer 12)",
        "quietpaw/sim/engine.py:5: import quietpaw.cli.main runs up: sim (layer 2) -> cli (layer 12)",
        "cycle cli -> sim -> cli: quietpaw/cli/main.py:1, quietpaw/sim/engine.py:3",
        "cycle config -> outputs -> config: quietpaw/config.py:1, quietpaw/outputs.py:1",
    ]
