"""The `vlm`, `detector` and `llm` blocks are strict: conf/ is the one home of their values
(the models hold no defaults), and a misspelt key or a bad value is one line naming it."""

from __future__ import annotations

import hydra.utils
import pytest
from omegaconf import OmegaConf
from pydantic import BaseModel

from lvdiffusor.detect import DetectorError, make_detector
from lvdiffusor.detect.config import CONFIGS as DETECTOR_CONFIGS
from lvdiffusor.llm import LlmConfigError, make_backend
from lvdiffusor.llm.config import CONFIGS as LLM_CONFIGS
from lvdiffusor.vlm import VlmSetupError, make_vlm
from lvdiffusor.vlm.config import CONFIGS as VLM_CONFIGS

GROUPS = {"vlm": VLM_CONFIGS, "detector": DETECTOR_CONFIGS, "llm": LLM_CONFIGS}


def _fields_with_defaults(model: type[BaseModel], prefix: str = "") -> list[str]:
    out = []
    for name, field in model.model_fields.items():
        if not field.is_required():
            out.append(prefix + name)
        if isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel):
            out += _fields_with_defaults(field.annotation, f"{prefix}{name}.")
    return out


@pytest.mark.parametrize("group", list(GROUPS))
def test_every_yaml_of_the_group_validates_and_the_code_holds_no_defaults(root, group):
    files = sorted((root / "conf" / group).glob("*.yaml"))
    assert {f.stem for f in files} == set(GROUPS[group])  # one model per backend file
    for f in files:
        block = OmegaConf.to_container(OmegaConf.load(f))
        target = block.pop("_target_")
        assert callable(hydra.utils.get_object(target)), f  # the class (or its constructor) the block builds
        GROUPS[group][block["name"]].model_validate(block)
    for model in GROUPS[group].values():
        assert _fields_with_defaults(model) == [], model.__name__


def _make(group, block, domain):
    return {"vlm": make_vlm, "detector": make_detector, "llm": lambda b, d: make_backend(b, [d])}[group](block, domain)


@pytest.mark.parametrize("group, key, value, message, error", [
    ("detector", "min_area", 0.001, "params.yaml detector.min_area: Extra inputs are not permitted", DetectorError),
    ("detector", "min_confidence", 1.5, "params.yaml detector.min_confidence: Input should be less than or equal to 1",
     DetectorError),
    ("vlm", "noise_sigmaa", 3.0, "params.yaml vlm.noise_sigmaa: Extra inputs are not permitted", VlmSetupError),
    ("llm", "max_reask", 2, "params.yaml llm.max_reask: Extra inputs are not permitted", LlmConfigError),
    ("llm", "temperature", -1.0, "params.yaml llm.temperature: Input should be greater than or equal to 0", LlmConfigError),
])
def test_a_bad_key_or_value_is_one_line_naming_it(params, dinner, group, key, value, message, error):
    block = {**OmegaConf.to_container(params[group]), key: value}
    with pytest.raises(error) as caught:
        _make(group, block, dinner)
    assert str(caught.value) == message


@pytest.mark.parametrize("group", list(GROUPS))
def test_a_missing_key_is_named(params, dinner, group):
    block = OmegaConf.to_container(params[group])
    key = next(k for k in block if k not in ("name", "_target_"))
    del block[key]
    with pytest.raises(Exception, match=rf"^params.yaml {group}.{key}: Field required$"):
        _make(group, block, dinner)


@pytest.mark.parametrize("group", list(GROUPS))
def test_every_target_of_the_group_is_instantiated(root, dinner, group):
    """Each YAML of the group builds its backend through make_*; a backend that needs what this
    machine lacks (diffusers, transformers, weights, an API key) refuses in one line of its own,
    never with Hydra's "Error locating target"."""
    errors = {"vlm": VlmSetupError, "detector": DetectorError, "llm": LlmConfigError}
    built = 0
    for f in sorted((root / "conf" / group).glob("*.yaml")):
        block = OmegaConf.to_container(OmegaConf.load(f))
        target = block["_target_"]
        try:
            backend = _make(group, block, dinner)
        except errors[group] as err:
            assert "_target_" not in str(err) and "\n" not in str(err), (f, str(err))
            continue
        cls = hydra.utils.get_object(target)
        assert isinstance(backend, cls if isinstance(cls, type) else cls.__self__), (f, type(backend))
        built += 1
    assert built >= 1  # the embedded default of every group builds here
