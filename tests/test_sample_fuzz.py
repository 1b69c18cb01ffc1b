"""`lvd sample` input fuzzed with hypothesis: never a traceback, one line per bad field.

Also drawn (issue 11): floats beyond float32 and up to 1e308, integers of hundreds of digits,
JSON nested far deeper than Python's recursion limit, and model files that load but carry a
bad workspace, a missing or bad SDE setting, or NaN and infinite weights.
"""

from __future__ import annotations

import json
import math
import os

import pytest
import torch
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from lvdiffusor.cli import main
from lvdiffusor.diffusion import new_model, save_model

# The examples per fuzz test: a share of the thorough count in the default run (the suite's time
# budget); LVD_FUZZ=thorough runs them all.
_SHARE = 1.0 if os.environ.get("LVD_FUZZ") == "thorough" else 0.4


def _examples(thorough: int) -> int:
    return max(10, int(thorough * _SHARE))


SMALL = {"hidden": 16, "category_embedding": 4, "time_embedding": 8, "fourier_scale": 16.0, "sigma_data": 0.5, "layers": 2,
         "attention_heads": 0, "orientation": "none", "sigma_min": 0.01, "sigma_max": 5.0, "eps": 1e-3}
CATEGORIES = ["plate", "fork", "knife", "spoon", "glass", "spork", "", "PLATE"]

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.floats(allow_nan=True, allow_infinity=True),  # float64: 1e39 .. 1e308 overflow float32
    st.sampled_from([3.5e38, 1e300, -1e308, 5e-324, 0.95, 1.5, 1e30]),  # beyond float32, wider than the table
    st.integers(min_value=-10, max_value=10),
    st.integers(min_value=10**300, max_value=10**401), st.integers(min_value=-(10**401), max_value=-(10**300)),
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


@pytest.fixture(scope="module")
def sampler_params(tmp_path_factory):
    """A params file holding only the `sampler` block (what `lvd sample` reads): Euler with few
    steps. The fuzz is of the input and model files; the project's params.yaml would cost each
    example a parse of every block, and its 200 Euler steps, for nothing the fuzz checks."""
    from omegaconf import OmegaConf

    from lvdiffusor.config import compose, to_dict

    path = tmp_path_factory.mktemp("fuzz-params") / "params.yaml"
    OmegaConf.save({"sampler": {**to_dict(compose(["sampler=euler"])["sampler"]), "steps": 8}}, path)
    return path


def _sample(src, out, model_path, capsys, params, *extra):
    """Returns (exit code, stderr lines) of `lvd sample` on src; a failure must have written nothing."""
    out.unlink(missing_ok=True)
    # main() returning (not raising) is the "no traceback" contract: the CLI catches only LvdError
    rc = main(["sample", "--domain", "dinner_vanilla", "--input", str(src), "--num-samples", "2",
               "--output", str(out), "--model", str(model_path), "--params", str(params), *extra])
    lines = capsys.readouterr().err.strip().splitlines()
    if rc != 0:
        assert rc == 2
        assert len(lines) == 1 and lines[0].startswith("lvd sample: error: "), lines
        assert not out.exists(), "a failed run writes no output"
    return rc, lines


def _fits(doc, dinner) -> bool:
    return all(o["width"] <= dinner.ws.width and o["height"] <= dinner.ws.height
               for s in doc["scenes"] for o in s["objects"])


@settings(max_examples=_examples(150), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=document)
def test_no_traceback_and_one_line_per_bad_input(doc, model_path, sampler_params, tmp_path, capsys, dinner):
    src = tmp_path / "in.json"
    src.write_text(json.dumps(doc))
    out = tmp_path / "out.json"
    rc, lines = _sample(src, out, model_path, capsys, sampler_params)
    if rc == 0:
        result = json.loads(out.read_text())
        assert len(result["scenes"]) == len(doc["scenes"])
        assert _fits(doc, dinner), "an object larger than the workspace is refused, never clipped"
        assert all(math.isfinite(o["x"]) and math.isfinite(o["y"])
                   for s in result["scenes"] for layout in s["samples"] for o in layout)


@settings(max_examples=_examples(30), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(depth=st.integers(min_value=900, max_value=200_000), opener=st.sampled_from(["[", '{"a":', '{"scenes":[']))
def test_deep_nesting_is_one_line(depth, opener, model_path, sampler_params, tmp_path, capsys):
    closer = {"[": "]", '{"a":': "}", '{"scenes":[': "]}"}[opener]
    src = tmp_path / "deep.json"
    src.write_text(opener * depth + "0" + closer * depth)
    rc, lines = _sample(src, tmp_path / "out.json", model_path, capsys, sampler_params)  # one line, exit 2 (checked there)
    assert rc == 2
    if depth >= 50_000:  # far beyond any recursion limit
        assert lines[0].endswith(f"{src}: not valid JSON: nested too deeply"), lines


GOOD_SCENES = {"scenes": [{"id": "s1", "objects": [{"category": "plate", "width": 0.26, "height": 0.26},
                                                   {"category": "fork", "width": 0.03, "height": 0.18}]}]}
bad_value = st.one_of(numbers, st.just(math.nan), st.just(-1.0), st.just(0), st.just([0.9]), st.just([0.9, 0.6, 1.0]),
                      st.just([math.inf, 0.6]), st.just(["0.9", "0.6"]),
                      st.dictionaries(st.text(max_size=3), numbers, max_size=2))
# (where in the model file, the key): a mutation is a replaced value, or a removed key (None)
OPTIONAL = ("eps", "fourier_scale")  # keys with a default in the model's code
PLACES = [("", "workspace"), ("", "max_objects"), ("", "categories"), ("", "domain"), ("model", "sigma_min"),
          ("model", "sigma_max"), ("model", "eps"), ("model", "hidden"), ("model", "fourier_scale"), ("", "weights")]


@settings(max_examples=_examples(80), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(place=st.sampled_from(PLACES), value=st.one_of(st.none(), bad_value), poison=st.sampled_from([None, math.nan, math.inf]))
# Found by this test: a time-embedding scale of 10**300 (an int) raised OverflowError in torch.
@example(place=("model", "fourier_scale"), value=10**300, poison=None)
@example(place=("model", "fourier_scale"), value=1e300, poison=None)
# Found by this test: a weights dict whose key holds a newline made the error two lines.
@example(place=("", "weights"), value={"\n": 0.0}, poison=None)
def test_bad_model_files_are_one_line_naming_the_file(place, value, poison, model_path, sampler_params, tmp_path, capsys):
    rec = torch.load(model_path, weights_only=True)
    where, key = place
    target = rec[where] if where else rec
    if value is None:
        target.pop(key, None)
    else:
        target[key] = value
    tensors = sorted(k for k, v in rec.get("weights", {}).items() if torch.is_tensor(v) and v.is_floating_point()) \
        if isinstance(rec.get("weights"), dict) else []
    if poison is not None and tensors:
        rec["weights"][tensors[0]] = rec["weights"][tensors[0]].clone().fill_(poison)
    bad = tmp_path / "bad.pt"
    torch.save(rec, bad)
    src = tmp_path / "in.json"
    src.write_text(json.dumps(GOOD_SCENES))
    rc, lines = _sample(src, tmp_path / "out.json", bad, capsys, sampler_params)
    if rc == 2:
        # the file and its field are named; a smaller but valid max_objects refuses the scene instead
        assert str(bad) in lines[0] or (key == "max_objects" and "the model takes at most" in lines[0]), lines
    else:  # only a value the reader may take (a valid sigma, a smaller eps, a removed default) gives goals
        assert poison is None or not tensors, "NaN or infinite weights are refused"
        assert value is not None or key in OPTIONAL, f"a model file without {key!r} is refused"
        assert key != "weights", "no drawn value is a valid set of weights"
