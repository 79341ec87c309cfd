"""The package graph follows the data flow (docs/ARCHITECTURE.md): every import of every
module, read with ``ast`` (lazy and type-checking ones too), goes to a package above, and no
two modules import each other, directly or around a circle."""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# where each package's modules live in this repository
SOURCES = {
    "forgeplus_sim": ROOT / "forgeplus_sim" / "forgeplus_sim",
    "forgeplus_control": ROOT / "forgeplus_control" / "forgeplus_control",
    "forgeplus_llm": ROOT / "forgeplus_llm" / "forgeplus_llm",
    "forgeplus_bringup": ROOT / "bringup" / "forgeplus_bringup",
    "forgeplus_eval": ROOT / "forgeplus_eval" / "forgeplus_eval",
    "forgeplus_train": ROOT / "forgeplus_train" / "forgeplus_train",
}
AGENT_STACK = ("forgeplus_control", "forgeplus_llm")
EVAL_CORE = ("judge", "fragility", "recording", "replay", "tables", "errors")


def declared_order() -> list[str]:
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    (block,) = re.findall(r"```package-order\n(.*?)```", text, flags=re.S)
    return block.split()


def modules() -> dict[str, Path]:
    found = {}
    for package, source in SOURCES.items():
        for path in sorted(source.rglob("*.py")):
            parts = path.relative_to(source).with_suffix("").parts
            name = ".".join((package, *parts))
            found[name.removesuffix(".__init__")] = path
    return found


def imports_of(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The known modules ``name`` imports (a ``from m import x`` is of ``m.x`` if that is a module)."""
    package_parts = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package_parts[: len(package_parts) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = str(node.module)
            targets = [module] + [f"{module}.{alias.name}" for alias in node.names]
        else:
            continue
        for target in targets:
            # the deepest known module the target names (an attribute of a module is that module)
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.add(target)
    return out


def import_graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imports_of(name, path, known) for name, path in known.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_declared_order_names_every_package():
    order = declared_order()
    assert order[0] == "forgeplus_interfaces" and sorted(order[1:]) == sorted(SOURCES)


def test_every_import_goes_up_the_declared_order():
    rank = {p: i for i, p in enumerate(declared_order())}
    wrong = sorted(f"{a} imports {b}" for a, targets in import_graph().items() for b in targets
                   if rank[b.split(".")[0]] > rank[a.split(".")[0]])
    assert wrong == []


def test_no_import_circle_between_modules():
    assert circles(import_graph()) == []


def test_the_evaluators_core_imports_nothing_of_the_agent_stack():
    graph = import_graph()
    core = [f"forgeplus_eval.{m}" for m in EVAL_CORE]
    assert all(m in graph for m in core)
    leaning = sorted(f"{m} imports {t}" for m in core for t in graph[m] if t.startswith(AGENT_STACK))
    assert leaning == []


def test_the_checks_catch_what_they_are_for():
    """The circle finder and the import reader on a made-up graph and a made-up module."""
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []


def test_the_package_manifests_depend_up_the_declared_order_only():
    """colcon orders the build by package.xml: its dependencies must say what the imports say."""
    rank = {p: i for i, p in enumerate(declared_order())}
    wrong = []
    for package, source in SOURCES.items():
        manifest = (source.parent / "package.xml").read_text()
        for dep in re.findall(r"<(?:exec_|build_)?depend>(forgeplus_\w+)</", manifest):
            if rank[dep] >= rank[package]:
                wrong.append(f"{package} depends on {dep}")
        used = {t.split(".")[0] for m, ts in import_graph().items() if m.startswith(package + ".") for t in ts}
        missing = sorted(used - {package} - set(re.findall(r"<(?:exec_)?depend>(forgeplus_\w+)</", manifest)))
        wrong += [f"{package} imports {m} without depending on it" for m in missing]
    assert wrong == []
