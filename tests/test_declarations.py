"""dvc.yaml declares exactly what each stage reads of the code: each stage depends on its script's
record (data/code/NAME.json, stage code), which holds every module of src/lvdiffusor that the
script imports (transitively, lazy imports and package __init__ files included) and no other
module; and the params it reads."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import yaml

from lvdiffusor import closure
from lvdiffusor.errors import LvdError
from lvdiffusor.jobs import code as code_job
from lvdiffusor.paths import code_record, code_records

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def _lazy_exports(package: str) -> dict[str, str]:
    return closure.lazy_exports(SRC, package)


def _imports(path: Path) -> set[str]:
    """Returns the lvdiffusor modules a file imports (names of modules, not of attributes)."""
    return closure.imports(SRC, path)


def import_closure(script: Path) -> set[Path]:
    """Returns the files of src/lvdiffusor that running `script` may execute."""
    return closure.import_closure(script, ROOT)


def _stages() -> list[tuple[str, Path, list[str]]]:
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    out = []
    for name, stage in spec.items():
        body = stage.get("do", stage)
        script = ROOT / body["cmd"].split()[1]
        out.append((name, script, list(body.get("deps", []))))
    return out


def _pipeline_stages() -> list[tuple[str, Path, list[str]]]:
    return [s for s in _stages() if s[1].name != code_job.SCRIPT]


@pytest.mark.parametrize("name,script,deps", _pipeline_stages(), ids=[s[0] for s in _pipeline_stages()])
def test_each_stage_depends_on_its_scripts_code_record_and_on_no_code_file(name, script, deps):
    record = str(code_record(ROOT, script).relative_to(ROOT))
    assert record in deps, f"stage {name}: its code record {record} is not among its deps"
    listed = [d for d in deps if d.startswith(("src/", "stages/"))]
    assert not listed, f"stage {name} lists code files itself; its record {record} stands for them: {listed}"


@pytest.mark.parametrize("name,script,deps", _pipeline_stages(), ids=[s[0] for s in _pipeline_stages()])
def test_the_code_record_holds_the_script_and_its_import_closure(name, script, deps):
    record = code_job.code_record_of(ROOT, script)
    assert record["script"] == str(script.relative_to(ROOT))
    files = {ROOT / f for f in record["files"]}
    modules = import_closure(script)
    data = {d for f in modules for d in closure.package_data(f)}
    assert files == {script} | modules | data, f"stage {name}"
    for f, digest in record["files"].items():
        assert digest == hashlib.sha256((ROOT / f).read_bytes()).hexdigest(), f


def test_a_stage_that_reads_package_data_depends_on_it():
    """The pixel detector reads its prototypes (detect/pixel_prototypes.json, refit by
    lvdiffusor.jobs.fit_prototypes): a refit must rerun detect and what detects (the baselines),
    and nothing that never builds a detector."""
    protos = "src/lvdiffusor/detect/pixel_prototypes.json"
    for script in ("detect", "baselines"):
        assert protos in code_job.code_record_of(ROOT, ROOT / "stages" / f"{script}.py")["files"], script
    assert protos not in code_job.code_record_of(ROOT, ROOT / "stages" / "train.py")["files"]


def test_package_data_is_the_files_beside_a_module_that_it_names(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "table.json").write_text("{}")
    (pkg / "unread.json").write_text("{}")
    (pkg / "other.py").write_text("")
    (pkg / "reader.py").write_text('from pathlib import Path\nTABLE = Path(__file__).with_name("table.json")\n')
    assert closure.package_data(pkg / "reader.py") == (pkg / "table.json",)
    assert closure.package_data(pkg / "other.py") == ()


def test_the_code_stage_depends_on_everything_the_walk_reads():
    """Stage code reads the scripts, the package's sources and the backend groups' `_target_`s: an
    edit to any of them reruns it (and then what the records that changed describe)."""
    (code,) = [s for s in _stages() if s[1].name == code_job.SCRIPT]
    body = _body(code[0])
    assert set(body["deps"]) == {"stages", "src/lvdiffusor", *(f"conf/{g}" for g in closure.FACTORIES.values())}
    assert body["outs"] == [str(code_records(ROOT).relative_to(ROOT))]
    assert "params" not in body, "stage code reads no params"


def test_code_records_change_with_the_closure_only_and_are_rewritten_byte_for_byte(tmp_path):
    """A record is a function of its files' bytes: written again with nothing edited, every record
    is the same file (DVC reruns nothing); an edit of a module reruns the stages whose closure holds
    it, and an edit of one outside it reruns none."""
    import shutil

    for part in ("stages", "src/lvdiffusor", "conf"):
        shutil.copytree(ROOT / part, tmp_path / part, ignore=shutil.ignore_patterns("__pycache__"))
    first = {p: p.read_bytes() for p in code_job.write_code_records(tmp_path)}
    assert {p.name for p in first} == {s[1].stem + ".json" for s in _pipeline_stages()}
    assert {p: p.read_bytes() for p in code_job.write_code_records(tmp_path)} == first
    (tmp_path / "src/lvdiffusor/sim/world.py").write_text("# edited\n", encoding="utf-8")
    changed = sorted(p.stem for p in code_job.write_code_records(tmp_path) if p.read_bytes() != first[p])
    assert changed == ["compare", "execute"]  # the executor, and the goal repair that compare's treatment borrows
    written = {p: p.read_bytes() for p in first}
    (tmp_path / "src/lvdiffusor/sim/world.py").write_text("def broken(:\n", encoding="utf-8")
    with pytest.raises(LvdError, match=r"sim/world.py: not valid Python \(line 1\)"):
        code_job.write_code_records(tmp_path)
    assert {p: p.read_bytes() for p in first} == written  # a failed write leaves the records as they were
    (tmp_path / "src/lvdiffusor/sim/world.py").unlink()
    (tmp_path / "src/lvdiffusor/sim/world.py").mkdir()
    with pytest.raises(LvdError, match="sim/world.py: cannot read it"):
        code_job.write_code_records(tmp_path)
    assert {p: p.read_bytes() for p in first} == written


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
