"""`lvd sample` input fuzzed with hypothesis: never a traceback, one line per bad field."""

from __future__ import annotations

import json

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lvdiffusor.cli import main
from lvdiffusor.diffusion import new_model, save_model

SMALL = {"hidden": 16, "category_embedding": 4, "time_embedding": 8, "sigma_min": 0.01, "sigma_max": 5.0, "eps": 1e-3}
CATEGORIES = ["plate", "fork", "knife", "spoon", "glass", "spork", "", "PLATE"]

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.integers(min_value=-10, max_value=10),
    st.text(max_size=3), st.none(), st.booleans(), st.lists(st.integers(), max_size=2),
)
good_number = st.floats(min_value=0.01, max_value=0.3)
obj = st.fixed_dictionaries(
    {},
    optional={
        "category": st.one_of(st.sampled_from(CATEGORIES), st.integers(), st.none()),
        "width": st.one_of(good_number, numbers),
        "height": st.one_of(good_number, numbers),
        "x": st.one_of(st.floats(min_value=-0.4, max_value=0.4), numbers),
        "y": st.one_of(st.floats(min_value=-0.3, max_value=0.3), numbers),
        "extra": numbers,
    },
)
scene = st.fixed_dictionaries(
    {},
    optional={
        "id": st.one_of(st.text(max_size=4), st.integers(), st.none()),
        "objects": st.one_of(st.lists(st.one_of(obj, numbers), max_size=12), numbers),
    },
)
document = st.one_of(
    st.fixed_dictionaries({"scenes": st.one_of(st.lists(st.one_of(scene, numbers), max_size=3), numbers)}),
    numbers,
    st.dictionaries(st.text(max_size=5), numbers, max_size=2),
)


@pytest.fixture(scope="module")
def model_path(tmp_path_factory, dinner):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("fuzz-model") / "full.pt"
    save_model(path, new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects, SMALL, "cpu"))
    return path


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=document)
def test_no_traceback_and_one_line_per_bad_input(doc, model_path, tmp_path, capsys):
    src = tmp_path / "in.json"
    src.write_text(json.dumps(doc))
    out = tmp_path / "out.json"
    out.unlink(missing_ok=True)
    # main() returning (not raising) is the "no traceback" contract: the CLI catches only LvdError
    rc = main(["sample", "--domain", "dinner_vanilla", "--input", str(src), "--num-samples", "2",
               "--output", str(out), "--model", str(model_path), "--solver", "euler"])
    captured = capsys.readouterr()
    if rc == 0:
        result = json.loads(out.read_text())
        assert len(result["scenes"]) == len(doc["scenes"])
    else:
        assert rc == 2
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("lvd sample: error: "), captured.err
        assert not out.exists(), "a failed run writes no output"
