"""The import graph of the project's packages is one-way: no cycles (function-level imports
included), bench never imports a method package by name, tasks imports only tasks, and no module
imports another module's private name."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bench", "tasks", "sid", "baselines")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(path: Path, modules: dict[str, Path]) -> list[tuple[str, list[str]]]:
    """(imported project module, names imported from it) for every import statement in the file."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.split(".")[0] in PACKAGES]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parent, base] if base else parent)
            if base.split(".")[0] not in PACKAGES:
                continue
            names = [a.name for a in node.names]
            subs = [f"{base}.{n}" for n in names if f"{base}.{n}" in modules]
            out += [(s, []) for s in subs]
            rest = [n for n in names if f"{base}.{n}" not in modules]
            if rest or not subs:
                out.append((base, rest))
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    g = {m: set() for m in modules}
    for m, p in modules.items():
        for target, _ in _imports(p, modules):
            while target not in modules and "." in target:
                target = target.rpartition(".")[0]
            if target in modules and target != m:
                g[m].add(target)
    return g


def _cycle(g: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(g[n]):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(g):
        if n not in state and (c := visit(n)):
            return c
    return None


def test_no_import_cycle():
    cycle = _cycle(_graph())
    assert cycle is None, " → ".join(cycle)


def test_the_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize("pkg,forbidden", [("bench", ("sid", "baselines")), ("tasks", ("bench", "sid", "baselines"))])
def test_layers(pkg, forbidden):
    bad = sorted(f"{m} → {t}" for m, ts in _graph().items() if m.split(".")[0] == pkg
                 for t in ts if t.split(".")[0] in forbidden)
    assert not bad, bad


def test_no_private_name_crosses_modules():
    modules = _modules()
    bad = []
    for m, p in modules.items():
        for target, names in _imports(p, modules):
            bad += [f"{m} imports {target}.{n}" for n in names if n.startswith("_") and not n.startswith("__")]
    assert not bad, bad
