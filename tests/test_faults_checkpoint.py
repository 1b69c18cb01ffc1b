"""Issue 28, item 7: a half-trained model that looks trained.

A training that is killed leaves in its model file the last checkpoint (written atomically every
train.checkpoint_every_s seconds). Such a file says it is unfinished ({"unfinished": {"step",
"steps"}}, a key only checkpoints carry: a finished file is the bytes it always was), and
`lvd sample`, `lvd execute`, the evaluate and execute stages and diffusion.load_model refuse it in
one line naming how to resume it; the two commands take it with --allow-unfinished (and say so on
stderr); `lvd train --resume` finishes it into the bytes of a run that was never stopped.
"""

from __future__ import annotations

import io
import json
import shutil

import pyarrow as pa
import pytest
import torch
from omegaconf import OmegaConf

from lvdiffusor.cli import main
from lvdiffusor.config import to_dict
from lvdiffusor.data import layout_schema, scenes_to_frame, write_table
from lvdiffusor.diffusion import ModelFileError, load_model, synthetic_scenes
from lvdiffusor.paths import Paths

RESUME = "resume it with `lvd train --domain dinner_vanilla --variant full --resume`"


class _Killed(Exception):
    """Stands for the SIGKILL of a training: raised from the MLflow logging of round `at`."""


class _KilledAt:
    """An MLflow run of train_variant whose process dies while it logs the losses of step `at`;
    the checkpoint after step at - 1 is then the last thing written to the model file."""

    def __init__(self, at: int):
        self.at = at

    def log_metrics(self, metrics, step=None):
        if step == self.at:
            raise _Killed(step)

    def log_artifact(self, path, artifact_path=None):
        raise AssertionError("a killed training logs no final files")

    def log_dataset(self, path, name, context="training"):
        raise AssertionError("a killed training logs no dataset")


@pytest.fixture(scope="module")
def trained(tmp_path_factory, params, dinner):
    """A small repository whose models/dinner_vanilla/full/seed0.pt holds the checkpoint of a
    training killed after step 3 of 6, and the bytes of that checkpoint and of the same training
    run to its end without a stop."""
    from lvdiffusor.jobs.train import train_variant

    root = tmp_path_factory.mktemp("repo")
    cfg = OmegaConf.to_container(params, resolve=True)
    cfg["model"].update(hidden=32, category_embedding=8, time_embedding=16)
    # a checkpoint after every round: the model file always holds the latest step
    cfg["train"].update(steps=6, epochs=100, batch_size=16, val_every_steps=1, checkpoint_every_s=1e-9,
                        num_threads=1, workers=1)
    (root / "params.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(cfg)))
    scenes = synthetic_scenes(dinner, 24, 0, "tr") + synthetic_scenes(dinner, 6, 1, "va")
    split = {s.id: ("train" if s.id.startswith("tr") else "val") for s in scenes}
    paths = Paths(root, dinner.name)
    df = scenes_to_frame(scenes, dinner.name, split)
    df["variant"] = "full"
    write_table(df, paths.dataset("full"), layout_schema({"variant": pa.string()}))
    params_cfg = OmegaConf.create(cfg)
    straight = root / "straight"
    train_variant(params_cfg, dinner, paths.dataset("full"), straight / "m.pt", straight / "m.json",
                  straight / "loss.csv", "full", seed=0)
    with pytest.raises(_Killed):
        train_variant(params_cfg, dinner, paths.dataset("full"), paths.model("full"), paths.train_metrics("full", 0),
                      paths.loss_curve("full", 0), "full", seed=0, run=_KilledAt(4))
    return {"root": root, "paths": paths, "checkpoint": paths.model("full").read_bytes(),
            "finished": (straight / "m.pt").read_bytes()}


def _checkpoint_at(trained, folder) -> str:
    """Returns the path of a copy of the killed training's checkpoint at models/dinner_vanilla/full/seed0.pt of `folder`."""
    path = Paths(folder, "dinner_vanilla").model("full")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(trained["checkpoint"])
    return str(path)


def test_a_checkpoint_says_it_is_unfinished_and_a_finished_file_does_not(trained):
    rec = torch.load(io.BytesIO(trained["checkpoint"]), weights_only=True)
    assert rec["unfinished"] == {"step": 3, "steps": 6}
    assert rec["metrics"]["steps"] == 3 and rec["metrics"]["stopped_by"] is None
    finished = torch.load(trained["root"] / "straight" / "m.pt", weights_only=True)
    assert "unfinished" not in finished and finished["metrics"]["stopped_by"] == "steps"


def test_load_model_refuses_a_checkpoint_naming_how_to_resume_it(trained, tmp_path):
    path = _checkpoint_at(trained, tmp_path)
    with pytest.raises(ModelFileError) as err:
        load_model(path, device="cpu")
    assert str(err.value) == f"{path}: an unfinished checkpoint (step 3 of 6); {RESUME}"
    model = load_model(path, device="cpu", allow_unfinished=True)
    assert model.unfinished == {"step": 3, "steps": 6} and model.metrics["steps"] == 3
    # a model file of another training seed names its seed; one outside models/D/V/ the file to resume
    other = tmp_path / "models" / "dinner_vanilla" / "no_llm" / "seed2.pt"
    other.parent.mkdir(parents=True)
    shutil.copy(path, other)
    with pytest.raises(ModelFileError, match=r"--variant no_llm --seed 2 --resume`$"):
        load_model(other)
    elsewhere = tmp_path / "copy.pt"
    shutil.copy(path, elsewhere)
    with pytest.raises(ModelFileError) as err:
        load_model(elsewhere)
    assert str(err.value) == (f"{elsewhere}: an unfinished checkpoint (step 3 of 6); resume its training with "
                              "`lvd train --domain dinner_vanilla --variant V --seed 0 --resume` "
                              "(it resumes models/dinner_vanilla/V/seed0.pt)")


def test_a_checkpoint_of_the_code_before_the_marker_is_refused_too(trained, tmp_path):
    """A checkpoint written before checkpoints carried the marker: its metrics' stopped_by is None."""
    path = _checkpoint_at(trained, tmp_path)
    rec = torch.load(path, weights_only=True)
    del rec["unfinished"]
    torch.save(rec, path)
    with pytest.raises(ModelFileError) as err:
        load_model(path)
    assert str(err.value) == f"{path}: an unfinished checkpoint (step 3 of 6); {RESUME}"


def _scenes(tmp_path):
    src = tmp_path / "scenes.json"
    src.write_text(json.dumps({"scenes": [{"id": "a", "objects": [
        {"category": "plate", "width": 0.26, "height": 0.26, "x": -0.25, "y": 0.0},
        {"category": "knife", "width": 0.02, "height": 0.21, "x": 0.3, "y": 0.0}]}]}))
    return src


def test_lvd_sample_refuses_a_checkpoint_unless_allowed(trained, tmp_path, capsys):
    path = _checkpoint_at(trained, tmp_path)
    out = tmp_path / "goals.json"
    argv = ["sample", "--domain", "dinner_vanilla", "--input", str(_scenes(tmp_path)), "--num-samples", "2",
            "--output", str(out), "--model", path, "--solver", "heun"]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == (f"lvd sample: error: {path}: an unfinished checkpoint (step 3 of 6); {RESUME}, "
                   "or pass --allow-unfinished\n")
    assert not out.exists()
    assert main([*argv, "--allow-unfinished"]) == 0
    captured = capsys.readouterr()
    assert captured.err == (f"lvd sample: warning: {path}: an unfinished checkpoint (step 3 of 6); "
                            "its goals come from a model not trained to its end\n")
    assert len(json.loads(out.read_text())["scenes"][0]["samples"]) == 2


def test_lvd_execute_refuses_a_checkpoint_unless_allowed(trained, tmp_path, capsys):
    path = _checkpoint_at(trained, tmp_path)
    out = tmp_path / "result.json"
    argv = ["execute", "--domain", "dinner_vanilla", "--input", str(_scenes(tmp_path)), "--output", str(out),
            "--model", path, "--seed", "1"]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == (f"lvd execute: error: {path}: an unfinished checkpoint (step 3 of 6); {RESUME}, "
                   "or pass --allow-unfinished\n")
    assert not out.exists()
    code = main([*argv, "--allow-unfinished"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.err.splitlines()[0] == (f"lvd execute: warning: {path}: an unfinished checkpoint (step 3 of 6); "
                                            "its goals come from a model not trained to its end")
    assert [o["category"] for o in json.loads(out.read_text())["scenes"][0]["objects"]] == ["plate", "knife"]


def test_the_evaluate_and_execute_stages_refuse_a_checkpoint(trained, tmp_path, params, dinner):
    import lvdiffusor.jobs.execute as execute_stage
    from lvdiffusor.evaluation.lineup import make_methods

    path = _checkpoint_at(trained, tmp_path)
    with pytest.raises(ModelFileError) as err:
        make_methods(params, dinner, lambda variant: path, [], baselines={}, variants=["full"])
    assert str(err.value) == f"{path}: an unfinished checkpoint (step 3 of 6); {RESUME}"
    with pytest.raises(ModelFileError) as err:
        execute_stage.execute_model(path, dinner, [], to_dict(params["sampler"]), None, 0)
    assert str(err.value) == f"{path}: an unfinished checkpoint (step 3 of 6); {RESUME}"


def test_lvd_train_resume_finishes_a_checkpoint_into_the_bytes_of_an_unstopped_run(trained, monkeypatch, capsys):
    root, paths = trained["root"], trained["paths"]
    assert paths.model("full").read_bytes() == trained["checkpoint"]
    monkeypatch.setenv("LVD_ROOT", str(root))
    monkeypatch.setenv("LVD_TRACKING", "0")
    assert main(["train", "--domain", "dinner_vanilla", "--variant", "full", "--resume",
                 "--params", str(root / "params.yaml")]) == 0
    assert "6 steps" in capsys.readouterr().out
    assert paths.model("full").read_bytes() == trained["finished"]
    assert load_model(paths.model("full"), device="cpu").unfinished is None
