"""One model for many functions (issue 32): the function-conditioned network, the joint model's
file, its binding to a domain, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_diffusion import NET, OWN_DISTRIBUTION, SMALL, SOLVER_OPTIONS

from lvdiffusor.diffusion import GraphScoreNet, VESDE, draw_goals, load_model, save_model
from lvdiffusor.diffusion.batching import concat_padded
from lvdiffusor.diffusion.function_conditioning import FunctionCondition
from lvdiffusor.diffusion.joint import JOINT, JointModelError
from lvdiffusor.diffusion.model import ModelFileError
from lvdiffusor.diffusion.synthetic import synthetic_scene
from lvdiffusor.diffusion.train import train_joint
from lvdiffusor.functions import Function, FunctionError, FunctionTokens
from lvdiffusor.scene import Scene, SceneObject

TRAIN = {"lr": 1e-3, "batch_size": 8, "batching": "random", "steps": 6, "epochs": 100, "patience_steps": 0,
         "warmup_steps": 1, "lr_schedule": "constant", "grad_clip": 1.0, "sigma_sampling": "log_uniform",
         "log_sigma_mean": -1.2, "log_sigma_std": 1.2, "ema_decay": 0.9, "val_every_steps": 3, "val_repeats": 1,
         "keep_best": False, "checkpoint_every_s": 1000.0, "num_threads": 1, "workers": 0}
YAW = dict(SMALL, orientation="embedded")


def _inputs(b=2, n=4, dims=2, categories=9):
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(b, n, dims, generator=gen)
    sizes = torch.rand(b, n, 2, generator=gen) * 0.3
    cats = torch.randint(categories, (b, n), generator=gen)
    mask = torch.ones(b, n, dtype=torch.bool)
    mask[1, -1] = False
    t = torch.tensor([0.3, 0.8])
    tokens = torch.tensor([[0, 2], [1, 3]])
    ws = torch.tensor([[0.9, 0.6], [1.4, 0.8]])
    return x, t, sizes, cats, mask, (tokens, ws)


def test_a_network_without_a_function_is_the_one_before_and_refuses_one():
    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    torch.manual_seed(0)
    plain = GraphScoreNet(9, sde.sigma, **NET)
    assert not any(k.startswith(("function", "film")) for k in plain.state_dict())
    x, t, sizes, cats, mask, function = _inputs()
    with pytest.raises(ValueError, match="reads no function, and one was given"):
        plain(x, t, sizes, cats, mask, function)
    # FiLM is built last and starts at zero: the same seed gives the same shared weights and, at
    # the start, the same scores as the network without a function.
    torch.manual_seed(0)
    film = GraphScoreNet(9, sde.sigma, function=FunctionCondition("film", 4, 8), **NET)
    for k, v in plain.state_dict().items():
        assert torch.equal(film.state_dict()[k], v), k
    with pytest.raises(ValueError, match="reads a function, and none was given"):
        film(x, t, sizes, cats, mask)
    assert torch.equal(film(x, t, sizes, cats, mask, function), plain(x, t, sizes, cats, mask))
    with pytest.raises(ValueError, match="conditioning 'words' is not one of film, tokens"):
        FunctionCondition("words", 4, 8)


@pytest.mark.parametrize("kind", ["film", "tokens"])
def test_the_function_changes_the_scores_and_padding_does_not(kind):
    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    torch.manual_seed(1)
    net = GraphScoreNet(9, sde.sigma, function=FunctionCondition(kind, 4, 8), **NET).eval()
    with torch.no_grad():  # a trained FiLM is not zero: give it weights
        for p in net.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    x, t, sizes, cats, mask, (tokens, ws) = _inputs()
    with torch.no_grad():
        out = net(x, t, sizes, cats, mask, (tokens, ws))
        other = net(x, t, sizes, cats, mask, (tokens.flip(0), ws))
        assert out.shape == x.shape
        assert not torch.allclose(out, other)  # the function is read
        assert torch.all(out[1, -1] == 0)  # a padded object's score is 0
        # one more padded slot changes no real object's score
        pad = lambda v: torch.cat([v, v[:, :1] * 0], dim=1)  # noqa: E731
        more = torch.cat([mask, torch.zeros(2, 1, dtype=torch.bool)], dim=1)
        wider = net(pad(x), t, pad(sizes), pad(cats), more, (tokens, ws))
    assert torch.allclose(wider[:, :4], out, atol=1e-5)


def _splits(domains, names, n=12):
    rng = np.random.default_rng(0)
    out = {}
    for name in names:
        d = domains[name]
        scenes = [synthetic_scene(d, rng, f"{name}_{i}") for i in range(n)]
        out[name] = (scenes[: n - 3], scenes[n - 3:])
    return out


@pytest.fixture(scope="module", params=[("film", "token"), ("tokens", "both"), ("film", "reflection")])
def joint_file(request, domains, tmp_path_factory):
    names = ["dinner_vanilla", "dinner_lefthanded", "office_vanilla"]  # no left-handed desk
    path = tmp_path_factory.mktemp("joint") / f"{request.param[0]}_{request.param[1]}.pt"
    result = train_joint(_splits(domains, names), [domains[n] for n in names], conditioning=request.param[0],
                         function_dim=8, hand=request.param[1], model_cfg=YAW, train_cfg=TRAIN, seed=0, out_path=path,
                         device="cpu")
    assert result.metrics["steps"] == TRAIN["steps"] and result.metrics["train_scenes"] == 27
    return path


def test_a_joint_model_draws_under_each_function_and_a_composed_one(joint_file, domains):
    model = load_model(joint_file, "cpu")
    hand = model.function["hand"]
    assert model.joint and model.domain == JOINT and len(model.categories) == 19
    assert list(model.function["domains"]) == ["dinner_vanilla", "dinner_lefthanded", "office_vanilla"]
    cfg = {**OWN_DISTRIBUTION, **SOLVER_OPTIONS["heun"]}
    scene = Scene("s1", [SceneObject("monitor", 0.55, 0.2), SceneObject("keyboard", 0.42, 0.14),
                         SceneObject("mouse", 0.065, 0.11)])
    with pytest.raises(JointModelError, match="bind it to a domain first"):
        draw_goals(model, [scene], 2, "heun", cfg, seed=0)
    for name in ("office_vanilla", "office_lefthanded"):  # office_lefthanded: a composition it never saw
        bound = model.for_domain(domains[name])
        left = domains[name].handedness == "left"
        read = Function.of({"scenario": "office", "hand": "right" if hand == "reflection" else domains[name].handedness})
        assert bound.domain == name and bound.workspace == domains[name].ws
        assert bound.binding.tokens == tuple(FunctionTokens().of(read))
        assert bound.binding.mirror == (None if hand == "token" else left)
        goals = draw_goals(bound, [scene], 3, "heun", cfg, seed=0)
        assert goals.positions[0].shape == (3, 3, 2)
        half = np.asarray(domains[name].ws.half_extent)
        assert np.all(np.abs(goals.positions[0]) <= half + 1e-9)
    # the function is read: the same scene and noise under another hand give other goals
    right = draw_goals(model.for_domain(domains["office_vanilla"]), [scene], 3, "heun", cfg, seed=0)
    left = draw_goals(model.for_domain(domains["office_lefthanded"]), [scene], 3, "heun", cfg, seed=0)
    assert not np.allclose(right.positions[0], left.positions[0])
    plate = Scene("s2", [SceneObject("plate", 0.26, 0.26), SceneObject("keyboard", 0.42, 0.14)])
    with pytest.raises(FunctionError) as err:
        draw_goals(model.for_domain(domains["office_vanilla"]), [plate], 1, "heun", cfg, seed=0)
    assert str(err.value) == ("scene s2: plate is not of the office scenario, so the scene cannot be drawn "
                              "under the function office, right hand")


def test_a_joint_model_file_is_checked(joint_file, domains, tmp_path):
    rec = torch.load(joint_file, weights_only=True)
    bad = dict(rec, function=dict(rec["function"], conditioning="words"))
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(ModelFileError, match=r"bad.pt: model file field 'function.conditioning'"):
        load_model(tmp_path / "bad.pt", "cpu")
    scenarios = dict(rec["function"]["scenarios"], office=["monitor", "hammer"])
    torch.save(dict(rec, function=dict(rec["function"], scenarios=scenarios)), tmp_path / "cats.pt")
    with pytest.raises(ModelFileError, match="'function.scenarios': 'hammer' is not in its categories"):
        load_model(tmp_path / "cats.pt", "cpu")
    plain = load_model(joint_file, "cpu").for_domain(domains["office_vanilla"])
    save_model(tmp_path / "again.pt", plain)  # a bound view saves the joint model it views
    again = load_model(tmp_path / "again.pt", "cpu")
    assert again.function == rec["function"]


def test_a_per_domain_model_cannot_be_bound(domains, tmp_path):
    from lvdiffusor.diffusion import new_model

    d = domains["office_vanilla"]
    model = new_model(d.name, d.categories, d.ws, d.max_objects, SMALL, "cpu")
    assert not model.joint and model.record()["function"] is None
    with pytest.raises(JointModelError, match="not a joint model"):
        model.for_domain(domains["office_lefthanded"])


def test_scenes_of_two_workspaces_share_a_batch(domains):
    from lvdiffusor.diffusion import new_model

    a, b = domains["dinner_vanilla"], domains["office_vanilla"]
    rng = np.random.default_rng(1)
    pa = new_model(a.name, a.categories, a.ws, a.max_objects, SMALL, "cpu").encode([synthetic_scene(a, rng, "a")])
    pb = new_model(b.name, b.categories, b.ws, b.max_objects, SMALL, "cpu").encode(
        [synthetic_scene(b, rng, "b"), synthetic_scene(b, rng, "c")])
    both = concat_padded([pa.with_function([[0, 2]], [[0.9, 0.6]]), pb.with_function([[1, 2]] * 2, [[1.4, 0.8]] * 2)])
    n = max(pa.x.shape[1], pb.x.shape[1])
    assert both.x.shape == (3, n, 2) and list(both.counts) == [*pa.counts, *pb.counts]
    assert torch.equal(both.x[0, : pa.x.shape[1]], pa.x[0]) and not both.mask[0, pa.x.shape[1]:].any()
    assert both.tokens.tolist() == [[0, 2], [1, 2], [1, 2]] and both.take(np.array([2])).tokens.tolist() == [[1, 2]]
    with pytest.raises(ValueError, match="cannot share a batch"):
        concat_padded([pa, pb.with_function([[1, 2]] * 2, [[1.4, 0.8]] * 2)])


@pytest.mark.parametrize("orientation", ["none", "embedded", "wrapped"])
def test_a_mirrored_scene_is_read_in_the_mirrored_frame(orientation):
    from lvdiffusor.diffusion.pose import reflect_state, state_dims, yaw_of_state, yaw_state
    from lvdiffusor.geometry import angular_distance

    k = torch.tensor([[0, 1, 2, 1]])
    if orientation != "none":  # the mirror of the state of yaw theta is the state of pi - theta
        yaw = torch.tensor([[0.3, 0.4, -1.1, 2.9]], dtype=torch.float64)
        state = torch.cat([torch.zeros(1, 4, 2, dtype=torch.float64), yaw_state(yaw, k, orientation)], dim=-1)
        back = yaw_of_state(reflect_state(state, k, orientation)[..., 2:], k, orientation)
        for i, sym in enumerate(["full", "none", "pi", "none"]):
            assert angular_distance(float(back[0, i]), np.pi - float(yaw[0, i]), sym) < 1e-9
    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    torch.manual_seed(2)
    orders = torch.tensor([0, 1, 2] * 3)
    net = GraphScoreNet(9, sde.sigma, function=FunctionCondition("film", 4, 8), orders=orders,
                        **dict(NET, orientation=orientation)).eval()
    with torch.no_grad():
        for p in net.parameters():
            p.add_(torch.randn_like(p) * 0.05)
        x, t, sizes, cats, mask, (tokens, ws) = _inputs(dims=state_dims(orientation))
        kk = orders[cats]
        flip = torch.tensor([True, False])
        mirrored = net(x, t, sizes, cats, mask, (tokens, ws, flip))
        plain = net(reflect_state(x, kk, orientation), t, sizes, cats, mask, (tokens, ws))
    # s(x | mirrored) = M s_net(M x): the mirrored scene's score is the plain score of its mirror, taken back
    from lvdiffusor.diffusion.pose import reflect_score

    assert torch.allclose(mirrored[0], reflect_score(plain, kk, orientation)[0], atol=1e-5)
    assert not torch.allclose(mirrored[1], reflect_score(plain, kk, orientation)[1], atol=1e-3)


def test_lvd_sample_takes_a_joint_model_for_each_domain_and_refuses_a_foreign_object(joint_file, domains, tmp_path,
                                                                                    capsys):
    import json

    from lvdiffusor.cli import main

    desk = {"scenes": [{"id": "d1", "objects": [{"category": "keyboard", "width": 0.42, "height": 0.14},
                                                {"category": "mouse", "width": 0.065, "height": 0.11}]}]}
    table = {"scenes": [{"id": "t1", "objects": [{"category": "plate", "width": 0.26, "height": 0.26},
                                                 {"category": "fork", "width": 0.03, "height": 0.18}]}]}
    for name in domains:
        doc = table if name.startswith("dinner") else desk
        src, out = tmp_path / f"{name}.json", tmp_path / f"{name}_out.json"
        src.write_text(json.dumps(doc))
        rc = main(["sample", "--domain", name, "--input", str(src), "--num-samples", "2", "--output", str(out),
                   "--model", str(joint_file), "--solver", "heun"])
        assert rc == 0, capsys.readouterr().err
        layouts = json.loads(out.read_text())["scenes"][0]["samples"]
        assert len(layouts) == 2 and [o["category"] for o in layouts[0]] == [o["category"] for o in doc["scenes"][0]["objects"]]
        half = domains[name].ws.half_extent
        assert all(abs(o["x"]) <= half[0] and abs(o["y"]) <= half[1] for lay in layouts for o in lay)
    capsys.readouterr()
    foreign = {"scenes": [{"id": "s1", "objects": [*desk["scenes"][0]["objects"], table["scenes"][0]["objects"][0]]}]}
    src = tmp_path / "foreign.json"
    src.write_text(json.dumps(foreign))
    rc = main(["sample", "--domain", "office_vanilla", "--input", str(src), "--num-samples", "1", "--output",
               str(tmp_path / "f_out.json"), "--model", str(joint_file), "--solver", "heun"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1
    assert "plate is not of the office scenario, so the scene cannot be drawn under the function office, right hand" in err[0]
    assert not (tmp_path / "f_out.json").exists()


def test_the_joint_models_and_their_seeds_follow_params(params):
    from omegaconf import OmegaConf

    from lvdiffusor.diffusion.joint import joint_models, joint_seeds

    cfg = OmegaConf.to_container(params, resolve=True)
    assert cfg["joint"]["held_out"] == ["office_lefthanded"]
    models = joint_models(cfg)
    assert models == {"all": list(cfg["domain_names"]),
                      "without_office_lefthanded": [d for d in cfg["domain_names"] if d != "office_lefthanded"]}
    assert joint_seeds(cfg, "all") == cfg["seeds"]
    assert joint_seeds(cfg, "without_office_lefthanded") == cfg["seeds"][:cfg["joint"]["held_out_seeds"]]
    one = dict(cfg, domain_names=["office_lefthanded"])  # the smoke profile: nothing left to train on
    assert joint_models(one) == {"all": ["office_lefthanded"]}
    with pytest.raises(JointModelError, match="joint.hand"):
        joint_models(dict(cfg, joint=dict(cfg["joint"], hand="left")))


def test_a_domain_record_of_the_joint_data_round_trips_and_is_checked(domains, tmp_path):
    import json

    from lvdiffusor.diffusion.pose import symmetries_of
    from lvdiffusor.functions import FunctionDomain

    d = domains["dinner_lefthanded"]
    rec = FunctionDomain.of(d)
    path = tmp_path / "d.json"
    path.write_text(json.dumps(rec.model_dump(mode="json")))
    back = FunctionDomain.read(path)
    assert back == rec and back.ws == d.ws and symmetries_of(back) == symmetries_of(d)
    assert Function.of_domain(back) == Function.of_domain(d)
    path.write_text(json.dumps(dict(rec.model_dump(mode="json"), handedness="both")))
    with pytest.raises(FunctionError, match=r"d.json: field 'handedness'"):
        FunctionDomain.read(path)
    with pytest.raises(FunctionError, match="not found"):
        FunctionDomain.read(tmp_path / "missing.json")


def test_the_mirrored_reference_mirrors_each_goal_in_x_and_turns_its_heading(domains):
    from types import SimpleNamespace

    from lvdiffusor.evaluation.methods import DiffusionMethod, MirroredMethod

    d = domains["office_lefthanded"]
    scene = Scene("s1", [SceneObject("mug", 0.11, 0.09), SceneObject("keyboard", 0.42, 0.14),
                         SceneObject("lamp", 0.17, 0.17)])

    def draw(model, query, k, solver, solver_cfg, seed):
        xy = [np.array([[[0.3, 0.1], [-0.05, -0.2], [0.5, 0.25]]] * k)]
        return SimpleNamespace(positions=xy, yaws=[np.array([[0.4, 0.2, 0.0]] * k)], nfe=1)

    inner = DiffusionMethod("mirrored", None, "heun", {}, draw)
    out = MirroredMethod(inner, lambda s: [d.symmetry(c) for c in s.categories]).generate([scene], 2, 0)
    goals = out.goals[0]
    assert goals.shape == (2, 3, 3)
    np.testing.assert_allclose(goals[0, :, :2], [[-0.3, 0.1], [0.05, -0.2], [-0.5, 0.25]])
    # the mug (symmetry none): pi - 0.4; the keyboard (pi): pi - 0.2 folded to -0.2; the lamp (full): 0
    np.testing.assert_allclose(goals[0, :, 2], [np.pi - 0.4, -0.2, 0.0], atol=1e-12)
