"""The layers of docs/ARCHITECTURE.md are the ones the imports draw.

bottom (lvdiffusor/*.py)  <-  libraries (vlm, detect, llm, diffusion, sim)  <-  evaluation
<-  reporting  <-  jobs  <-  bench  <-  commands  <-  cli

A module imports only from its own layer or the layers below it; a library imports no other
library; the bottom imports no package; and no two modules import each other, directly or
through others (every import counts, those inside functions too)."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest
from test_declarations import SRC, _imports

PACKAGE = SRC / "lvdiffusor"
LIBRARIES = ("vlm", "detect", "llm", "diffusion", "sim")
# Each layer above the libraries and the ones below it that it may import.
UPPER = ["evaluation", "reporting", "jobs", "bench", "commands", "cli"]


def layer_of(module: str) -> str:
    """Returns the layer of a dotted module name of the package: "bottom", a library's name, or
    one of UPPER."""
    parts = module.split(".")
    if len(parts) == 1:
        return "bottom"  # the package's __init__
    if parts[1] in LIBRARIES or parts[1] in UPPER:
        return parts[1]
    return "bottom"


def allowed(src: str, dst: str) -> bool:
    """Whether a module of layer `src` may import one of layer `dst`."""
    if src == dst or dst == "bottom":
        return True
    if src == "bottom":
        return False
    if src in LIBRARIES:
        return False  # a library imports the bottom only, never another library
    if dst in LIBRARIES:
        return True
    return UPPER.index(dst) < UPPER.index(src)


def module_name(path: Path, src: Path = SRC) -> str:
    rel = path.relative_to(src).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def build_graph(src: Path) -> dict[str, set[str]]:
    """Returns {module: the package's modules it imports} of the package under `src`."""
    files = list((src / "lvdiffusor").rglob("*.py"))
    names = {module_name(p, src) for p in files}
    out = {}
    for p in files:
        deps = set()
        for name in _imports(p):
            while name and name not in names:
                name = name.rpartition(".")[0]
            if name and name != "lvdiffusor":
                deps.add(name)
        out[module_name(p, src)] = deps - {module_name(p, src)}
    return out


@functools.cache
def graph() -> dict[str, set[str]]:
    return build_graph(SRC)


def upward_imports(g: dict[str, set[str]]) -> list[str]:
    return sorted(f"{m} ({layer_of(m)}) imports {d} ({layer_of(d)})"
                  for m, deps in g.items() for d in deps if not allowed(layer_of(m), layer_of(d)))


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Returns the strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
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

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_no_import_runs_up_a_layer():
    assert upward_imports(graph()) == []


def test_no_import_cycles():
    assert cycles(graph()) == []


def test_the_bottom_imports_no_package_and_names_is_a_leaf():
    g = graph()
    bottom = {m for m in g if layer_of(m) == "bottom"}
    assert {"lvdiffusor.scene", "lvdiffusor.domains", "lvdiffusor.data", "lvdiffusor.names"} <= bottom
    assert {d for m in bottom for d in g[m]} <= bottom
    assert g["lvdiffusor.names"] == set()  # the one home of names imports nothing of the package


def test_stage_scripts_call_jobs_only():
    for script in sorted((SRC.parent / "stages").glob("*.py")):
        mods = {n for n in _imports(script)}
        assert mods == {f"lvdiffusor.jobs.{script.stem}"}, script.name


@pytest.mark.parametrize("planted, culprit", [
    ("from lvdiffusor.jobs.pipeline import stage_main\n", "lvdiffusor.sim.planted (sim) imports lvdiffusor.jobs.pipeline (jobs)"),
    ("from lvdiffusor.diffusion import load_model\n",
     "lvdiffusor.sim.planted (sim) imports lvdiffusor.diffusion.model (diffusion)"),
    ("def f():\n    from lvdiffusor.reporting import report\n",
     "lvdiffusor.sim.planted (sim) imports lvdiffusor.reporting.report (reporting)"),
])
def test_a_planted_upward_import_is_caught(tmp_path, planted, culprit):
    """The check fails on an upward import planted in a copy of the package (a library importing a
    job, another library, or the report from inside a function)."""
    import shutil

    copy = tmp_path / "src" / "lvdiffusor"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "sim" / "planted.py").write_text(planted)
    g = build_graph(tmp_path / "src")
    assert culprit in upward_imports(g)
    assert upward_imports({k: v for k, v in g.items() if k != "lvdiffusor.sim.planted"}) == []


def test_a_planted_cycle_is_caught():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
