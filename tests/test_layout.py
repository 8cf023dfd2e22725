"""Layout rules the import linter does not check (docs/developer/code-map.md): lazy imports say why,
plugins declare every member the loop reads."""

from __future__ import annotations

import ast
from collections.abc import Callable
from pathlib import Path

import pytest
from omegaconf import DictConfig

from slcli.config.build import assemble

ROOT = Path(__file__).resolve().parents[1]


def _function_imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Import statements inside a function body (not under ``if TYPE_CHECKING``)."""
    found: list[ast.Import | ast.ImportFrom] = []
    for function in ast.walk(tree):
        if isinstance(function, ast.FunctionDef | ast.AsyncFunctionDef):
            found += [n for n in ast.walk(function) if isinstance(n, ast.Import | ast.ImportFrom)]
    return found


def test_every_import_inside_a_function_says_it_is_lazy() -> None:
    """An import inside a function is there to keep start-up fast (or reaches an optional
    extra), and its line says so (``# lazy: <why>``); any other belongs at the top."""
    missing = []
    for path in sorted((ROOT / "slcli").rglob("*.py")):
        lines = path.read_text().splitlines()
        for node in _function_imports(ast.parse("\n".join(lines), str(path))):
            if "# lazy:" not in lines[node.lineno - 1]:
                missing.append(f"{path.relative_to(ROOT)}:{node.lineno}: {lines[node.lineno - 1]}")
    assert missing == []


@pytest.mark.parametrize(
    ("overrides", "safety_distance_m", "height_agl_m"),
    [
        (["allocation=nullspace_qp"], 1.45, None),
        (["allocation=slsqp", "allocation.safety_distance_m=1.2"], 1.2, None),
        (["allocation=least_norm"], 0.0, None),
        (["scenario=terrain_following", "scenario.trajectory.height_agl_m=4"], 1.45, 4.0),
    ],
)
def test_plugins_declare_what_the_loop_reads(
    compose: Callable[..., DictConfig],
    overrides: list[str],
    safety_distance_m: float,
    height_agl_m: float | None,
) -> None:
    """The loop reads the allocator's d_s and the trajectory's target AGL through their
    interfaces (``Allocator.safety_distance_m``, ``Trajectory.height_agl_m``): every shipped
    plugin has them."""
    system = assemble(compose(*overrides))
    assert system.allocator.safety_distance_m == safety_distance_m
    assert system.trajectory.height_agl_m == height_agl_m
