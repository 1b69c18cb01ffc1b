"""Every default of the `model`, `train` and `sampler` blocks lives in conf/ only (issue 27): the
diffusion code reads it from the validated block or fails, naming params.yaml's key.

Two nets: an AST scan of src/lvdiffusor/diffusion (and of the report's sampler description) for a
value typed again in code (a `.get(KEY, fallback)`, a keyword default, a field default or a dict
literal, for a KEY of conf/sampler/**, conf/model/ or conf/train/), and calls of each entry point
without the config-driven argument, which must fail.
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest
import torch
import yaml
from test_diffusion import SMALL

from lvdiffusor.config import to_dict
from lvdiffusor.diffusion import SOLVERS, VESDE, DSMLoss, GraphScoreNet, draw_goals, new_model, sample_goals, train_model
from lvdiffusor.diffusion.config import DiffusionConfigError
from lvdiffusor.diffusion.model import MODEL_KEYS, NET_KEYS, ModelFileError, check_record
from lvdiffusor.diffusion.sampler_config import SHARED_SAMPLER_KEYS, SOLVER_CONFIGS
from lvdiffusor.diffusion.samplers import get_sigmas_karras
from lvdiffusor.scene import Scene, SceneObject

ROOT = Path(__file__).resolve().parents[1]
DIFFUSION = ROOT / "src" / "lvdiffusor" / "diffusion"
REPORT = ROOT / "src" / "lvdiffusor" / "reporting" / "report.py"
# Too generic to mean a config key on their own (`name` is every block's choice of a group file).
GENERIC = {"defaults", "name"}


def _keys(node) -> set[str]:
    if isinstance(node, dict):
        return {str(k) for k in node} | {k for v in node.values() for k in _keys(v)}
    return set()


def _conf_keys(*patterns: str) -> set[str]:
    keys = set()
    for pattern in patterns:
        for path in (ROOT / "conf").glob(pattern):
            keys |= _keys(yaml.safe_load(path.read_text()) or {})
    return keys - GENERIC


SAMPLER_KEYS = _conf_keys("sampler/**/*.yaml") | {"guidance"}  # guidance: the group mounted at sampler.guidance
CONF_KEYS = SAMPLER_KEYS | _conf_keys("model/*.yaml", "train/*.yaml")


def _is_literal(node: ast.AST) -> bool:
    if isinstance(node, ast.UnaryOp):
        return _is_literal(node.operand)
    return isinstance(node, ast.Constant)


def _field_without_default(node: ast.AST) -> bool:
    """pydantic's Field(gt=0) or dataclasses' field(...) with neither a default nor a factory."""
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("Field", "field")
            and not node.args and not {k.arg for k in node.keywords} & {"default", "default_factory"})


def duplicated_defaults(source: str, keys: set[str], receivers: tuple[str, ...] = ()) -> list[str]:
    """Returns 'line: what' for each value of a config key that `source` types in code: a fallback
    of .get/.pop/.setdefault/getattr, a parameter's default, a class field's default, a literal in a
    dict or a keyword argument. With `receivers`, only fallbacks read from an expression that names
    one of them (the report reads many other mappings)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id == "getattr" and node.args:
                receiver, args = node.args[0], node.args[1:]
            elif isinstance(f, ast.Attribute) and f.attr in ("get", "pop", "setdefault"):
                receiver, args = f.value, node.args
            else:
                receiver, args = None, []
            if (len(args) >= 2 and isinstance(args[0], ast.Constant) and args[0].value in keys
                    and (not receivers or any(r in ast.unparse(receiver) for r in receivers))):
                found.append(f"{node.lineno}: {ast.unparse(node)}")
            if not receivers:
                found += [f"{node.lineno}: {k.arg}={ast.unparse(k.value)} in {ast.unparse(f)}(...)"
                          for k in node.keywords if k.arg in keys and _is_literal(k.value)]
        if receivers:
            continue
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            a = node.args
            positional = a.posonlyargs + a.args
            pairs = list(zip(positional[len(positional) - len(a.defaults):], a.defaults))
            pairs += [(arg, d) for arg, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None]
            found += [f"{node.lineno}: parameter {arg.arg}={ast.unparse(d)}" for arg, d in pairs if arg.arg in keys]
        elif isinstance(node, ast.ClassDef):
            for stmt in node.body:
                target = (stmt.target if isinstance(stmt, ast.AnnAssign) else
                          stmt.targets[0] if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 else None)
                if (isinstance(target, ast.Name) and target.id in keys and stmt.value is not None
                        and not _field_without_default(stmt.value)):
                    found.append(f"{stmt.lineno}: field {target.id} = {ast.unparse(stmt.value)}")
        elif isinstance(node, ast.Dict):
            found += [f"{node.lineno}: {{{k.value!r}: {ast.unparse(v)}}}" for k, v in zip(node.keys, node.values)
                      if isinstance(k, ast.Constant) and k.value in keys and _is_literal(v)]
    return found


def test_the_scan_knows_the_keys_of_conf():
    assert {"temperature", "prior", "num_threads", "rho", "steps", "rtol", "denoise", "weight", "sigma_end",
            "iterations", "support", "repulsion", "guidance"} <= SAMPLER_KEYS
    assert {"sigma_max", "eps", "hidden", "fourier_scale", "batching", "lr"} <= CONF_KEYS


def test_the_scan_finds_each_kind_of_duplicated_default():
    planted = '''
def draw(cfg, steps: int = 12, *, rho=7.0):
    t = cfg.get("temperature", 1.0)
    p = cfg.pop("prior", "iid")
    g = getattr(cfg, "guidance", None)
    return VESDE(sigma_min=0.01, sigma_max=50.0), {"weight": 1.5}

class M:
    eps: float = 1e-3
    hidden: int = Field(128, ge=1)
    lr: float = Field(gt=0)
'''
    found = duplicated_defaults(planted, CONF_KEYS)
    for what in ("steps=12", "rho=7.0", "'temperature', 1.0", "'prior', 'iid'", "'guidance', None", "sigma_min=0.01",
                 "sigma_max=50.0", "{'weight': 1.5}", "field eps", "field hidden"):
        assert any(what in f for f in found), (what, found)
    assert not any("field lr" in f for f in found)  # a Field without a default is required
    assert duplicated_defaults("sampler.get('temperature', 1.0)\nruns.get('steps', 0)\n", SAMPLER_KEYS,
                               ("sampler",)) == ["1: sampler.get('temperature', 1.0)"]


@pytest.mark.parametrize("path", sorted(DIFFUSION.glob("*.py")), ids=lambda p: p.name)
def test_the_diffusion_code_types_no_config_value(path):
    assert duplicated_defaults(path.read_text(), CONF_KEYS) == []


def test_the_report_describes_the_sampler_without_fallbacks():
    from lvdiffusor.reporting.report import ReportError, _sampler_value

    assert duplicated_defaults(REPORT.read_text(), SAMPLER_KEYS, ("sampler", "guidance", "repulsion")) == []
    with pytest.raises(ReportError, match=r"params\.yaml sampler\.temperature: missing"):
        _sampler_value({"prior": "orthogonal"}, "temperature")


def _required(fn, names) -> list[str]:
    """Returns the parameters among `names` that `fn` lacks or gives a default."""
    sig = inspect.signature(fn)
    return [n for n in names if n not in sig.parameters or sig.parameters[n].default is not inspect.Parameter.empty]


def test_the_entry_points_take_their_settings_without_defaults():
    assert _required(VESDE, ["sigma_min", "sigma_max"]) == []
    assert _required(GraphScoreNet, NET_KEYS) == []
    assert _required(DSMLoss, ["eps"]) == []
    assert _required(get_sigmas_karras, ["rho"]) == []
    assert _required(draw_goals, ["solver", "solver_cfg", "seed"]) == []
    assert _required(sample_goals, ["solver", "solver_cfg", "seed"]) == []
    assert _required(train_model, ["model_cfg", "train_cfg", "seed"]) == []
    for name, solve in SOLVERS.items():
        own = [k for k in SOLVER_CONFIGS[name].model_fields if k not in SHARED_SAMPLER_KEYS and k != "name"]
        assert own and _required(solve, own) == [], name
        assert all(inspect.signature(solve).parameters[k].kind is inspect.Parameter.KEYWORD_ONLY for k in own), name


def test_a_call_without_a_setting_fails():
    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    x = torch.zeros(1, 2, 2)
    for name, solve in SOLVERS.items():
        with pytest.raises(TypeError, match="required keyword-only argument"):
            solve(lambda x, t: -x, x, sde, 1e-3)
    for call in (lambda: VESDE(), lambda: VESDE(sigma_min=0.01), lambda: DSMLoss(sde),
                 lambda: GraphScoreNet(3, sde.sigma, hidden=8), lambda: get_sigmas_karras(4, 0.01, 5.0)):
        with pytest.raises(TypeError, match="required"):
            call()


@pytest.fixture(scope="module")
def model(dinner):
    torch.manual_seed(0)
    return new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects, SMALL, "cpu")


SCENES = [Scene("q", [SceneObject("plate", 0.26, 0.26), SceneObject("fork", 0.03, 0.18)])]


def test_sampling_with_a_block_that_lacks_a_key_names_it(model, params):
    block = to_dict(params.sampler)
    assert set(SHARED_SAMPLER_KEYS) <= set(block)
    goals = draw_goals(model, SCENES, 2, block["name"], block, 0)  # the whole block samples
    assert goals.positions[0].shape == (2, 2, 2)
    for key in [k for k in block if k not in ("name", "guidance")]:
        with pytest.raises(DiffusionConfigError, match=rf"^params\.yaml sampler\.{key}: Field required$"):
            draw_goals(model, SCENES, 2, block["name"], {k: v for k, v in block.items() if k != key}, 0)
    for nested in ("guidance", "repulsion"):
        for key in block[nested]:
            part = {k: v for k, v in block[nested].items() if k != key}
            with pytest.raises(DiffusionConfigError, match=rf"^params\.yaml sampler\.{nested}\.{key}: Field required$"):
                draw_goals(model, SCENES, 2, block["name"], {**block, nested: part}, 0)
    # another solver with the shared keys only: its own come from conf/sampler/NAME.yaml or not at all
    shared = {k: block[k] for k in SHARED_SAMPLER_KEYS}
    with pytest.raises(DiffusionConfigError, match=r"^params\.yaml sampler\.rtol: Field required$"):
        draw_goals(model, SCENES, 2, "rk45", shared, 0)
    with pytest.raises(DiffusionConfigError, match=r"^params\.yaml sampler\.name: 'heun' is not the solver"):
        draw_goals(model, SCENES, 2, "rk45", {**block, "name": "heun", "rtol": 1e-5, "atol": 1e-5, "denoise": True}, 0)
    with pytest.raises(TypeError):
        draw_goals(model, SCENES, 2, block["name"])  # no block, no fallback


def test_sampling_without_guidance_is_the_one_key_left_out(model, params):
    """The line-up's Ours (unguided) drops the guidance block: that, None and weight 0 sample alike."""
    block = {k: v for k, v in to_dict(params.sampler).items() if k != "name"}
    name = params.sampler.name
    left_out = draw_goals(model, SCENES, 2, name, {k: v for k, v in block.items() if k != "guidance"}, 1).positions[0]
    none = draw_goals(model, SCENES, 2, name, {**block, "guidance": None}, 1).positions[0]
    zero = draw_goals(model, SCENES, 2, name, {**block, "guidance": {**block["guidance"], "weight": 0.0}}, 1).positions[0]
    assert (left_out == none).all() and (left_out == zero).all()


def test_a_model_config_that_lacks_a_key_names_it(dinner, model):
    for key in MODEL_KEYS:
        with pytest.raises(DiffusionConfigError, match=rf"^params\.yaml model\.{key}: Field required"):
            new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects,
                      {k: v for k, v in SMALL.items() if k != key}, "cpu")
    rec = model.record()
    check_record(rec, "m.pt")
    for key in MODEL_KEYS:
        with pytest.raises(ModelFileError, match=rf"m\.pt: model file field 'model\.{key}': Field required"):
            check_record({**rec, "model": {k: v for k, v in rec["model"].items() if k != key}}, "m.pt")
