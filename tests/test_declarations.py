"""dvc.yaml declares exactly what each stage reads of the code: every module of src/lvdiffusor that
the stage script imports (transitively, lazy imports and package __init__ files included) is a
dependency, and no other module is."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def _module_file(name: str) -> Path | None:
    base = SRC / Path(*name.split("."))
    if (base / "__init__.py").exists():
        return base / "__init__.py"
    if base.with_suffix(".py").exists():
        return base.with_suffix(".py")
    return None


@functools.cache
def _lazy_exports(package: str) -> dict[str, str]:
    """Returns a package's PEP 562 exports (`_EXPORTS` in its __init__: name -> module of the
    package), which `from package import name` imports on first use; {} for other modules."""
    f = _module_file(package)
    if f is None or f.name != "__init__.py":
        return {}
    for node in ast.parse(f.read_text(encoding="utf-8")).body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        if any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in targets):
            return ast.literal_eval(node.value)
    return {}


def _imports(path: Path) -> set[str]:
    """Returns the lvdiffusor modules a file imports (names of modules, not of attributes)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names if a.name.split(".")[0] == "lvdiffusor"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and node.module.split(".")[0] == "lvdiffusor":
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names if _module_file(f"{node.module}.{a.name}")}
            lazy = _lazy_exports(node.module)
            names |= {f"{node.module}.{lazy[a.name]}" for a in node.names if a.name in lazy}
    return names


# The backend factories, which build the class that their config group's `_target_` names
# (lvdiffusor.config.instantiate): a script that imports one may run every backend of the group.
FACTORIES = {"lvdiffusor.vlm": "vlm", "lvdiffusor.detect": "detector", "lvdiffusor.llm": "llm"}


@functools.cache
def group_targets(group: str) -> tuple[str, ...]:
    """Returns the modules of the `_target_`s of conf/<group>/*.yaml."""
    out = []
    for f in sorted((ROOT / "conf" / group).glob("*.yaml")):
        target = (yaml.safe_load(f.read_text()) or {}).get("_target_")
        if target:
            parts = target.split(".")
            out.append(next(".".join(parts[:k]) for k in range(len(parts), 0, -1) if _module_file(".".join(parts[:k]))))
    return tuple(out)


def _file_imports(path: Path) -> set[str]:
    """_imports(path), and for a backend factory's package the modules of its group's targets."""
    names = _imports(path)
    for package, group in FACTORIES.items():
        if path == _module_file(package):
            names |= set(group_targets(group))
    return names


def import_closure(script: Path) -> set[Path]:
    """Returns the files of src/lvdiffusor that running `script` may execute."""
    seen: set[Path] = set()
    todo = [script]
    while todo:
        for name in _file_imports(todo.pop()):
            parts = name.split(".")
            for k in range(1, len(parts) + 1):  # a package's __init__ runs before its modules
                f = _module_file(".".join(parts[:k]))
                if f is not None and f not in seen:
                    seen.add(f)
                    todo.append(f)
    return seen


def _stages() -> list[tuple[str, Path, list[str]]]:
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    out = []
    for name, stage in spec.items():
        body = stage.get("do", stage)
        script = ROOT / body["cmd"].split()[1]
        out.append((name, script, [d for d in body.get("deps", []) if d.startswith("src/")]))
    return out


@pytest.mark.parametrize("name,script,deps", _stages(), ids=[s[0] for s in _stages()])
def test_code_deps_are_the_import_closure(name, script, deps):
    declared = {ROOT / d for d in deps}
    closure = import_closure(script)
    missing = sorted(str(f.relative_to(ROOT)) for f in closure if not any(f == d or d in f.parents for d in declared))
    assert not missing, f"stage {name} imports modules dvc.yaml does not list as deps: {missing}"
    files = {f for d in declared for f in ([d] if d.is_file() else d.rglob("*.py"))}
    extra = sorted(str(f.relative_to(ROOT)) for f in files - closure)
    assert not extra, f"stage {name} lists deps it never imports (edits there rerun it for nothing): {extra}"
    assert (ROOT / "stages" / script.name) in {ROOT / d for d in _body(name).get("deps", [])}, f"{name}: its script"


def _body(name: str) -> dict:
    stage = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"][name]
    return stage.get("do", stage)


def test_the_closure_follows_lazy_imports_and_package_inits():
    closure = import_closure(ROOT / "stages" / "train.py")
    names = {str(f.relative_to(SRC)) for f in closure}
    assert {"lvdiffusor/__init__.py", "lvdiffusor/scene.py", "lvdiffusor/diffusion/__init__.py"} <= names
    assert "lvdiffusor/sim/world.py" not in names
    # The diffusion package's names load on first use: training's closure holds no solver.
    assert "lvdiffusor/diffusion/samplers.py" not in names and "lvdiffusor/diffusion/guidance.py" not in names
    assert "lvdiffusor/diffusion/model.py" in names
    # nor how goals are sampled: a change to the sampler block's models does not retrain
    assert "lvdiffusor/diffusion/sampler_config.py" not in names and "lvdiffusor/diffusion/repulsion.py" not in names
    assert "lvdiffusor/diffusion/config.py" in names


def test_the_closure_follows_a_packages_lazy_exports(tmp_path):
    """`from lvdiffusor.diffusion import load_model` runs diffusion/model.py (and what it imports)
    although the package's __init__ imports nothing at its top: the walker reads `_EXPORTS`."""
    script = tmp_path / "uses_api.py"
    script.write_text("from lvdiffusor.diffusion import load_model, sample_goals\n")
    names = {str(f.relative_to(SRC)) for f in import_closure(script)}
    assert {"lvdiffusor/diffusion/model.py", "lvdiffusor/diffusion/goals.py", "lvdiffusor/diffusion/samplers.py",
            "lvdiffusor/diffusion/guidance.py"} <= names
    assert "lvdiffusor/diffusion/train.py" not in names
    import importlib

    import lvdiffusor.diffusion as pkg
    for name, module in _lazy_exports("lvdiffusor.diffusion").items():
        assert getattr(pkg, name) is getattr(importlib.import_module(f"lvdiffusor.diffusion.{module}"), name), name
    assert set(pkg.__all__) == set(_lazy_exports("lvdiffusor.diffusion"))


def test_the_read_recorder_records_config_model_and_worker_reads(tmp_path):
    """tests/read_recorder, which the params half of this promise rests on (the smoke repro
    records each stage's reads and test_pipeline compares them with dvc.yaml), records a key
    exactly when a process resolves it: through the config, a validated model's fields (nested
    ones too) or a model pickled to a spawned worker; validating a block records nothing."""
    import subprocess
    import sys

    from pipeline_repo import recorded_reads, recording_env

    script = tmp_path / "reader.py"
    script.write_text(
        "import multiprocessing, sys\n"
        "from lvdiffusor.config import load_params, to_dict\n"
        "from lvdiffusor.domains import load_domain\n"
        "def field(domain):\n"
        "    return domain.max_objects\n"
        "if __name__ == '__main__':\n"
        "    p = load_params(sys.argv[1])\n"
        "    d = load_domain(p, 'dinner_vanilla')\n"
        "    assert p.seed == 0 and list(p.seeds)[0] == 0\n"
        "    to_dict(p.model)\n"
        "    d.workspace.width\n"
        "    d.kl_pairs\n"
        "    with multiprocessing.get_context('spawn').Pool(1) as pool:\n"
        "        assert pool.apply(field, (d,)) == d.__dict__['max_objects']\n"
    )
    folder = tmp_path / "reads"
    env = {**__import__("os").environ, **recording_env(folder)}
    proc = subprocess.run([sys.executable, str(script), str(ROOT / "params.yaml")], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    reads = recorded_reads(folder)
    (argv,) = reads
    assert argv[0] == str(script)
    model_keys = {f"model.{k}" for k in yaml.safe_load((ROOT / "params.yaml").read_text())["model"]}
    assert reads[argv] == {"seed", "seeds", *model_keys, "domains.dinner_vanilla.workspace.width",
                           "domains.dinner_vanilla.kl_pairs", "domains.dinner_vanilla.max_objects"}


def test_dvc_lock_holds_only_stages_that_dvc_yaml_defines():
    """DVC updates a stage's dvc.lock entry when the stage runs and never drops one: an entry of a
    stage that dvc.yaml no longer defines attests an output the code does not make."""
    from pipeline_repo import stage_names

    defined = stage_names(ROOT, yaml.safe_load((ROOT / "params.yaml").read_text())["domain_names"])
    locked = set(yaml.load((ROOT / "dvc.lock").read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))["stages"])
    assert locked - defined == set()


# params.yaml keys whose value names a file or folder (from the project root) that a stage reads
# through them: DVC tracks the file by its hash only if the stage lists it among its deps.
PATH_KEYS = ("vlm.conventions", "llm.examples")


def test_files_that_params_name_are_deps_of_the_stages_that_read_them():
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    checked = set()
    for name, stage in spec.items():
        body = stage.get("do", stage)
        declared = [p for p in body.get("params", []) if isinstance(p, str)]
        deps = body.get("deps", [])
        for key in PATH_KEYS:
            if not any(key == d or key.startswith(d + ".") for d in declared):
                continue
            value = params
            for part in key.split("."):
                value = value[part]
            assert (ROOT / value).exists(), f"params.yaml {key}: {value} does not exist"
            covered = [d for d in deps if value == d or value.startswith(d.rstrip("/") + "/")]
            assert covered, f"stage {name} reads {key} ({value}) but does not list it among its deps"
            checked.add((name, key))
    # the check reached the stages that draw (vlm) and those that ask the LLM (llm)
    assert {("imagine", "vlm.conventions"), ("baselines", "vlm.conventions"), ("refine", "llm.examples")} <= checked
