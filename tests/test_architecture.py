"""The house's one direction of imports (docs/architecture.md): each room of `irr_jax` imports only rooms on its own
layer or below, the command line (`irr_jax.cli`, `irr_jax.cli_support`) is imported by nothing outside it, and no
module imports itself through others. The checker is tested on a planted arrow and a planted circle too."""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
# bottom to top; a room may import its own layer and those below (docs/architecture.md draws this)
LAYERS = (("stats", "progress", "runtime"), ("envs",), ("encoders",), ("policies",), ("evaluation",),
          ("data", "pretraining"), ("imitation",), ("rewards",), ("agents",), ("external",),
          ("benchmarks", "experiments", "perf"), ("cli", "cli_support"))
LAYER = {room: i for i, rooms in enumerate(LAYERS) for room in rooms}


def module_graph(package: pathlib.Path) -> dict[str, set[str]]:
    """{module: the package's modules it imports} for every .py file under `package` (any depth, lazy imports
    inside functions included)."""
    base = package.parent
    mods = {}
    for f in package.rglob("*.py"):
        parts = list(f.relative_to(base).with_suffix("").parts)
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    graph = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            for n in names:
                while n and n not in mods:
                    n = n.rpartition(".")[0]
                if n and n != m:
                    graph[m].add(n)
    return graph


def room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def upward_arrows(graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{m} -> {t}" for m, ts in graph.items() for t in ts
                  if LAYER.get(room(t), -1) > LAYER.get(room(m), len(LAYERS)))


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected sets of two or more modules (package faces, `__init__` re-exports, left out)."""
    faces = {m for m in graph if any(o.startswith(m + ".") for o in graph)}
    g = {m: {t for t in ts if t not in faces} for m, ts in graph.items() if m not in faces}
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    return out


@pytest.fixture(scope="module")
def graph():
    return module_graph(ROOT / "irr_jax")


def test_every_room_has_a_layer(graph):
    assert {room(m) for m in graph} - {"irr_jax"} <= set(LAYER), sorted({room(m) for m in graph} - set(LAYER))


def test_no_import_runs_back_up_and_nothing_imports_the_command_line(graph):
    assert upward_arrows(graph) == []


def test_no_import_circles(graph):
    assert circles(graph) == []


def test_the_checker_finds_a_planted_arrow_and_a_planted_circle(tmp_path):
    pkg = tmp_path / "irr_jax"
    for name, body in {"__init__.py": "", "envs/__init__.py": "", "cli/__init__.py": "",
                       "envs/a.py": "def f():\n    from irr_jax.cli.main import run\n",  # the library knows the CLI
                       "cli/main.py": "from irr_jax.envs.a import f\n\ndef run():\n    pass\n",
                       "envs/b.py": "from irr_jax.envs.c import x\ny = 1\n",
                       "envs/c.py": "from irr_jax.envs.b import y\nx = 2\n"}.items():
        (pkg / name).parent.mkdir(parents=True, exist_ok=True)
        (pkg / name).write_text(body)
    g = module_graph(pkg)
    assert upward_arrows(g) == ["irr_jax.envs.a -> irr_jax.cli.main"]
    assert sorted(circles(g)) == [["irr_jax.cli.main", "irr_jax.envs.a"], ["irr_jax.envs.b", "irr_jax.envs.c"]]
