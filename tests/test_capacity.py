"""`lvd bench capacity`: its settings' syntax and the models it reads instead of training."""

from __future__ import annotations

import pytest
import torch

from lvdiffusor.bench.capacity import main, parse_settings
from lvdiffusor.diffusion.sampler_config import merge_sampler
from lvdiffusor.errors import LvdError


def test_settings_split_into_model_train_and_sampler_overrides():
    got = parse_settings("base; model.hidden=96,train.steps=3000; sampler.temperature=0.8,sampler.steps=20;")
    assert got == [
        ("base", {}, {}, {}),
        ("model.hidden=96,train.steps=3000", {"hidden": 96}, {"steps": 3000}, {}),
        ("sampler.temperature=0.8,sampler.steps=20", {}, {}, {"temperature": 0.8, "steps": 20}),
    ]


def test_a_nested_sampler_key_overrides_one_key_of_its_block():
    got = parse_settings("sampler.repulsion.weight=3,sampler.repulsion.sigma_end=0.2,sampler.guidance.weight=0")
    over = got[0][3]
    assert over == {"repulsion": {"weight": 3, "sigma_end": 0.2}, "guidance": {"weight": 0}}
    base = {"temperature": 0.8, "repulsion": {"weight": 0.0, "sigma_full": 0.5, "sigma_end": 0.1},
            "guidance": {"weight": 1.5, "iterations": 16}}
    assert merge_sampler(base, over) == {"temperature": 0.8,
                                         "repulsion": {"weight": 3, "sigma_full": 0.5, "sigma_end": 0.2},
                                         "guidance": {"weight": 0, "iterations": 16}}
    assert base["repulsion"]["weight"] == 0.0  # the base block is not changed
    # None (a report row's "without") and a plain value replace the key
    assert merge_sampler(base, {"guidance": None, "temperature": 1.0}) == {**base, "guidance": None, "temperature": 1.0}


@pytest.mark.parametrize("bad", ["hidden=96", "optim.lr=1", "sampler.name=rk45", "sampler.guidance=0", "model.=3",
                                 "sampler.repulsion.weight.x=1", "model.repulsion.weight=1", "sampler.prior.x=1"])
def test_a_bad_setting_is_named(bad):
    with pytest.raises(LvdError, match="--settings"):
        parse_settings(f"base; {bad}")


def test_read_models_take_only_sampler_settings(tmp_path):
    with pytest.raises(LvdError, match="--models"):
        main(["--domain", "dinner_vanilla", "--dataset", str(tmp_path / "none.parquet"), "--models", str(tmp_path),
              "--settings", "base; train.steps=10"])


def test_repeats_sample_each_model_with_its_own_seeds(tmp_path, monkeypatch, capsys):
    """--repeats R: every model is sampled R times, at seeds seed + 1000 r, and the scores are the
    means over all runs, with the coverage's spread printed."""
    from types import SimpleNamespace

    import numpy as np

    runs = []
    coverage = iter([0.01, 0.03, 0.02, 0.04])

    def fake_run(scenes, methods, domain, k, seed, desc=""):
        runs.append((methods[0].key, seed))
        c = next(coverage) if methods[0].key == "ours" else 0.5
        score = SimpleNamespace(coverage=[c], goal_distance=[2 * c], rates={"functional_accuracy": 1.0, "collision_rate": 0.0})
        return SimpleNamespace(scores={methods[0].key: score})

    for seed in (0, 5):
        (tmp_path / f"seed{seed}.pt").write_bytes(b"")
    monkeypatch.setattr("lvdiffusor.jobs.train.read_splits", lambda path, domain: (["a"], ["b"]))
    monkeypatch.setattr("lvdiffusor.diffusion.load_model", lambda path: SimpleNamespace(score_net=torch.nn.Linear(2, 2)))
    monkeypatch.setattr("lvdiffusor.evaluation.lookup.Lookup", lambda domain, train: None)
    monkeypatch.setattr("lvdiffusor.evaluation.run_methods", fake_run)
    args = ["--domain", "dinner_vanilla", "--dataset", "d.parquet", "--models", str(tmp_path), "--seeds", "0,5"]
    assert main([*args, "--repeats", "2"]) == 0
    assert runs == [("lookup", 0), ("ours", 0), ("ours", 1000), ("ours", 5), ("ours", 1005)]
    line = capsys.readouterr().out.splitlines()[-1]
    assert f"coverage 0.0250 (sd {np.std([0.01, 0.03, 0.02, 0.04]):.4f} over 4 runs)" in line
    assert "goal distance 0.0500" in line
    with pytest.raises(LvdError, match="--repeats"):
        main([*args, "--repeats", "0"])


def test_score_on_a_hand_made_val_set_beside_the_val_split(tmp_path, monkeypatch, capsys):
    """--score-on val --score-on benchmarks/val/D.json: each setting is scored on both scene sets
    (one row each) with the same models; the hand-made set's scenes are the ones scored."""
    from types import SimpleNamespace

    from conftest import ROOT

    scored = []

    def fake_run(scenes, methods, domain, k, seed, desc=""):
        scored.append((methods[0].key, len(scenes), getattr(scenes[0], "id", scenes[0])))
        score = SimpleNamespace(coverage=[0.02], goal_distance=[0.04], rates={"functional_accuracy": 1.0, "collision_rate": 0.0})
        return SimpleNamespace(scores={methods[0].key: score})

    (tmp_path / "seed0.pt").write_bytes(b"")
    monkeypatch.setattr("lvdiffusor.jobs.train.read_splits", lambda path, domain: (["a"], ["b"]))
    monkeypatch.setattr("lvdiffusor.diffusion.load_model", lambda path: SimpleNamespace(score_net=torch.nn.Linear(2, 2)))
    monkeypatch.setattr("lvdiffusor.evaluation.lookup.Lookup", lambda domain, train: None)
    monkeypatch.setattr("lvdiffusor.evaluation.run_methods", fake_run)
    val_set = str(ROOT / "benchmarks" / "val" / "dinner_lefthanded.json")
    assert main(["--domain", "dinner_lefthanded", "--dataset", "d.parquet", "--models", str(tmp_path),
                 "--score-on", "val", "--score-on", val_set]) == 0
    assert scored[0] == ("lookup", 1, "b") and scored[1][:2] == ("lookup", 16)
    assert scored[1][2].startswith("val-dinner_lefthanded-")
    assert [s[:2] for s in scored[2:]] == [("ours", 1), ("ours", 16)]
    out = capsys.readouterr().out.splitlines()
    assert out[-2].startswith("  base [val split]") and out[-1].startswith(f"  base [{val_set}]")
