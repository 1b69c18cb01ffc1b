"""`lvd bench capacity`: its settings' syntax and the models it reads instead of training."""

from __future__ import annotations

import pytest

from lvdiffusor.diffusion.capacity import main, parse_settings
from lvdiffusor.errors import LvdError


def test_settings_split_into_model_train_and_sampler_overrides():
    got = parse_settings("base; model.hidden=96,train.steps=3000; sampler.temperature=0.8,sampler.steps=20;")
    assert got == [
        ("base", {}, {}, {}),
        ("model.hidden=96,train.steps=3000", {"hidden": 96}, {"steps": 3000}, {}),
        ("sampler.temperature=0.8,sampler.steps=20", {}, {}, {"temperature": 0.8, "steps": 20}),
    ]


@pytest.mark.parametrize("bad", ["hidden=96", "optim.lr=1", "sampler.name=rk45", "sampler.guidance=0", "model.=3"])
def test_a_bad_setting_is_named(bad):
    with pytest.raises(LvdError, match="--settings"):
        parse_settings(f"base; {bad}")


def test_read_models_take_only_sampler_settings(tmp_path):
    with pytest.raises(LvdError, match="--models"):
        main(["--domain", "dinner_vanilla", "--dataset", str(tmp_path / "none.parquet"), "--models", str(tmp_path),
              "--settings", "base; train.steps=10"])
