"""The mock's modules import one another one way only: no circle, not even for type hints."""

import ast
from pathlib import Path

import sitl_mock

PKG = Path(sitl_mock.__file__).parent


def _imports(path: Path) -> set[str]:
    """sitl_mock modules ``path`` imports anywhere in the file (TYPE_CHECKING blocks included)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sitl_mock"):
            if node.module == "sitl_mock":  # from sitl_mock import commands, modes
                out.update(f"sitl_mock.{a.name}" for a in node.names)
            else:
                out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("sitl_mock."))
    return out


def _graph() -> dict[str, set[str]]:
    mods = {f"sitl_mock.{p.stem}": p for p in PKG.glob("*.py") if p.stem != "__init__"}
    return {m: {d for d in _imports(p) if d in mods and d != m} for m, p in mods.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (found := visit(d)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_cycle_finder_finds_a_two_module_circle():
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_sitl_mock_has_no_import_circle():
    graph = _graph()
    assert "sitl_mock.commands" in graph["sitl_mock.autopilot"]  # the analysis sees the edges
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])
