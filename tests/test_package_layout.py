"""The package's shape (docs/DESIGN.md, "Architecture"): no import circle among its modules,
counting imports inside functions too, and every module under 400 lines."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "a1_brax"
MAX_LINES = 400


def import_graph() -> dict[str, set[str]]:
    """Module name -> the package modules it imports anywhere in its file."""
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    graph = {}
    for path in PACKAGE.glob("*.py"):
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.module == "a1_brax" or (node.level == 1 and node.module is None):
                    deps |= {a.name for a in node.names}
                elif node.module and node.module.startswith("a1_brax."):
                    deps.add(node.module.split(".")[1])
                elif node.level == 1 and node.module:
                    deps.add(node.module.split(".")[0])
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".")[1] for a in node.names if a.name.startswith("a1_brax.")}
        graph[path.stem] = (deps & modules) - {path.stem}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state, stack = {}, []

    def visit(module):
        state[module] = "open"
        stack.append(module)
        for dep in sorted(graph[module]):
            if state.get(dep) == "open":
                return stack[stack.index(dep):] + [dep]
            if dep not in state and (cycle := visit(dep)):
                return cycle
        stack.pop()
        state[module] = "done"
        return None

    for module in sorted(graph):
        if module not in state and (cycle := visit(module)):
            return cycle
    return None


def test_the_cycle_finder_finds_a_circle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_circle_in_the_package():
    graph = import_graph()
    assert {"env", "trainer", "runs", "evaluation"} <= set(graph)
    assert "checkpoint" in graph["runs"] and "env" in graph["trainer"]  # the parser sees imports
    assert find_cycle(graph) is None, f"import circle: {' -> '.join(find_cycle(graph))}"


def test_the_trainer_knows_no_run_machinery():
    assert not graph_closure("trainer") & {"runs", "checkpoint", "runfiles", "logger", "train"}


def graph_closure(module: str) -> set[str]:
    graph, seen, todo = import_graph(), set(), [module]
    while todo:
        for dep in graph[todo.pop()] - seen:
            seen.add(dep)
            todo.append(dep)
    return seen


def test_every_module_is_under_the_line_limit():
    long = {p.name: n for p in PACKAGE.glob("*.py") if (n := len(p.read_text().splitlines())) >= MAX_LINES}
    assert not long, f"modules of {MAX_LINES} lines or more: {long}"
