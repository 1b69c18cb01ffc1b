"""The diffusion model: SDE, score network (shapes, masking, equivariance), loss, solvers,
the model file, training (loss falls, toy distribution recovered, resume, NaN guard)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lvdiffusor.diffusion import (
    SOLVERS,
    VESDE,
    DSMLoss,
    GraphScoreNet,
    ModelFileError,
    SceneInputError,
    TrainingDiverged,
    draw_goals,
    load_model,
    new_model,
    pad_scenes,
    sample_goals,
    save_model,
    synthetic_scenes,
    train_model,
)
from lvdiffusor.diffusion.samplers import get_sigmas_karras
from lvdiffusor.functional import is_functional
from lvdiffusor.scene import Scene, SceneObject, Workspace

SMALL = {"hidden": 32, "category_embedding": 8, "time_embedding": 16, "fourier_scale": 16.0, "sigma_data": 0.5,
         "layers": 2, "attention_heads": 0, "orientation": "none", "sigma_min": 0.01, "sigma_max": 5.0, "eps": 1e-3}


def upright(vocabulary):
    """pad_scenes's orientation arguments for a position-only model of this vocabulary."""
    return {"orientation": "none", "orders": [1] * len(vocabulary)}


# SMALL's network sizes, as GraphScoreNet takes them
NET = {k: SMALL[k] for k in ("hidden", "category_embedding", "time_embedding", "fourier_scale", "sigma_data",
                             "layers", "attention_heads", "orientation")}
# The sampler blocks the tests sample with: each solver's options of conf/sampler/NAME.yaml, and the
# model's own distribution (temperature 1, iid prior draws, torch's threads, no repulsion, unguided).
SOLVER_OPTIONS = {"rk45": {"rtol": 1e-5, "atol": 1e-5, "denoise": True}, "euler": {"steps": 200, "denoise": True},
                  "heun": {"steps": 12, "rho": 7.0}, "dpm2": {"steps": 10, "rho": 7.0}}
OWN_DISTRIBUTION = {"num_threads": 0, "temperature": 1.0, "prior": "iid",
                    "repulsion": {"weight": 0.0, "sigma_full": 0.5, "sigma_end": 0.1}}


def sampler_block(solver: str, **change) -> dict:
    """Returns a complete sampler block of `solver` (without guidance), with `change` applied."""
    return {**SOLVER_OPTIONS[solver], **OWN_DISTRIBUTION, **change}


def _toy(n: int, seed: int, prefix: str) -> list[Scene]:
    """Two objects at a fixed relative offset: the fork 0.2 m left of the plate, same y."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        x, y = rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1)
        out.append(Scene(f"{prefix}{k}", [SceneObject("plate", 0.26, 0.26, x, y),
                                          SceneObject("fork", 0.03, 0.18, x - 0.2, y)]))
    return out




def _batch(b=3, n=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, n, 2, generator=g), torch.rand(b, generator=g), torch.rand(b, n, 2, generator=g),
            torch.randint(0, 9, (b, n), generator=g), torch.ones(b, n, dtype=torch.bool))


# --- SDE --------------------------------------------------------------------------------------

def test_sigma_is_geometric_and_inverts():
    sde = VESDE(sigma_min=0.01, sigma_max=50.0)
    t = torch.tensor([0.0, 0.5, 1.0])
    assert torch.allclose(sde.sigma(t), torch.tensor([0.01, math.sqrt(0.01 * 50), 50.0]), rtol=1e-5)
    assert torch.allclose(sde.t_of_sigma(sde.sigma(t)), t, atol=1e-6)
    _, g = sde.sde(torch.zeros(3, 1, 2), t)
    # g(t)^2 = d sigma^2 / dt
    h = 1e-3
    num = (sde.sigma(t[1:2] + h) ** 2 - sde.sigma(t[1:2] - h) ** 2) / (2 * h)
    assert torch.allclose(g[1:2] ** 2, num, rtol=1e-3)
    prior = sde.prior_sampling((20000, 2), torch.Generator().manual_seed(0))
    assert abs(float(prior.std()) - 50.0) < 1.0


def test_karras_schedule_ends_at_zero():
    s = get_sigmas_karras(5, 0.01, 50.0, rho=7.0)
    assert s.shape == (6,) and s[0] == pytest.approx(50.0) and s[-2] == pytest.approx(0.01) and s[-1] == 0
    assert bool((s[:-1] > s[1:]).all())


# --- score network ----------------------------------------------------------------------------

def test_default_network_has_about_180k_parameters(params):
    from lvdiffusor.config import to_dict

    cats = list("abcdefghi")
    model = new_model("d", cats, Workspace(0.9, 0.6), 8, to_dict(params.model), "cpu",
                      symmetries={c: ("none", "pi", "full")[k % 3] for k, c in enumerate(cats)})
    n = sum(p.numel() for p in model.score_net.parameters())
    assert 160_000 <= n <= 200_000


def test_shapes_and_output_scaled_by_sigma():
    torch.manual_seed(0)
    sde = VESDE(sigma_min=0.01, sigma_max=50.0)
    net = GraphScoreNet(9, sde.sigma, **NET)
    x, t, s, c, m = _batch()
    out = net(x, t, s, c, m)
    assert out.shape == (3, 5, 2) and torch.isfinite(out).all()
    # the raw output is divided by sigma(t): scores at t = 1 are ~1/50 of those at sigma ~ 1
    hi = net(x, torch.ones(3), s, c, m).abs().mean()
    lo = net(x, sde.t_of_sigma(torch.ones(3)), s, c, m).abs().mean()
    assert hi < lo / 5


def test_padded_objects_change_nothing():
    torch.manual_seed(0)
    net = GraphScoreNet(9, VESDE(sigma_min=0.01, sigma_max=50.0).sigma, **NET)
    x, t, s, c, m = _batch()
    out = net(x, t, s, c, m)
    pad = lambda a, fill: torch.cat([a, fill], dim=1)
    xp = pad(x, torch.randn(3, 3, 2) * 100)
    sp = pad(s, torch.rand(3, 3, 2))
    cp = pad(c, torch.randint(0, 9, (3, 3)))
    mp = pad(m, torch.zeros(3, 3, dtype=torch.bool))
    outp = net(xp, t, sp, cp, mp)
    assert torch.allclose(outp[:, :5], out, atol=1e-5)
    assert bool((outp[:, 5:] == 0).all())
    # a scene of 2 real objects in a batch padded to 5 equals the same scene alone
    alone = net(x[:1, :2], t[:1], s[:1, :2], c[:1, :2], m[:1, :2])
    m2 = m.clone()
    m2[0, 2:] = False
    assert torch.allclose(net(x, t, s, c, m2)[0, :2], alone[0], atol=1e-5)


def test_permutation_equivariant():
    torch.manual_seed(1)
    net = GraphScoreNet(9, VESDE(sigma_min=0.01, sigma_max=50.0).sigma, **NET)
    x, t, s, c, m = _batch(n=6)
    perm = torch.randperm(6)
    out = net(x, t, s, c, m)
    out_p = net(x[:, perm], t, s[:, perm], c[:, perm], m[:, perm])
    assert torch.allclose(out[:, perm], out_p, atol=1e-5)
    # and not trivially so: moving one object changes the others' scores
    x2 = x.clone()
    x2[:, 0] += 1.0
    assert not torch.allclose(net(x2, t, s, c, m)[:, 1:], out[:, 1:], atol=1e-4)


def test_bad_scenes_are_named(dinner):
    ok = SceneObject("plate", 0.26, 0.26)
    cases = {
        "category 'spork'": Scene("s1", [ok, SceneObject("spork", 0.1, 0.1)]),
        "empty": Scene("s1", []),
        "at most": Scene("s1", [ok] * (dinner.max_objects + 1)),
        "width": Scene("s1", [SceneObject("plate", float("nan"), 0.2)]),
    }
    for needle, scene in cases.items():
        with pytest.raises(SceneInputError, match=needle) as err:
            pad_scenes([scene], dinner.categories, dinner.ws.half_extent, dinner.max_objects, **upright(dinner.categories))
        assert "scene s1" in str(err.value)
    with pytest.raises(SceneInputError, match="object 0: x is not finite"):
        pad_scenes([Scene("s1", [ok])], dinner.categories, dinner.ws.half_extent, 8, require_positions=True,
                   **upright(dinner.categories))


def test_padding_normalises_by_half_extent(dinner):
    scene = Scene("a", [SceneObject("plate", 0.26, 0.26, 0.45, -0.3), SceneObject("fork", 0.03, 0.18, 0.0, 0.15)])
    b = pad_scenes([scene, Scene("b", [SceneObject("knife", 0.02, 0.2, 0, 0)])], dinner.categories,
                   dinner.ws.half_extent, dinner.max_objects, **upright(dinner.categories))
    assert b.x.shape == (2, 2, 2) and b.mask.tolist() == [[True, True], [True, False]]
    assert torch.allclose(b.x[0], torch.tensor([[1.0, -1.0], [0.0, 0.5]]))
    assert b.categories[0].tolist() == [dinner.category_index("plate"), dinner.category_index("fork")]


# --- loss, training ---------------------------------------------------------------------------

def test_dsm_loss_is_sigma_weighted_residual():
    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    loss = DSMLoss(sde, eps=1e-3)

    class Perfect(torch.nn.Module):
        """The exact score when the data are a point mass at the origin: -x / sigma^2."""

        def forward(self, x, t, sizes, cats, mask):
            return -x / sde.sigma(t)[:, None, None] ** 2

    from lvdiffusor.diffusion.batching import PaddedScenes

    b = PaddedScenes(torch.zeros(4, 3, 2), torch.ones(4, 3, 2), torch.zeros(4, 3, dtype=torch.long),
                     torch.ones(4, 3, dtype=torch.bool), np.full(4, 3), torch.ones(4, 3, dtype=torch.long))
    t, z = loss.draw(b, torch.Generator().manual_seed(0))
    assert float(loss(Perfect(), b, t, z)) == pytest.approx(0.0, abs=1e-8)
    zero = torch.nn.Module()
    zero.forward = lambda x, t, s, c, m: torch.zeros_like(x)  # loss = E||z||^2 = 6 per scene
    assert float(loss(zero, b, t, z)) == pytest.approx(float(z.square().sum() / 4), rel=1e-6)


def test_log_normal_noise_levels_stay_in_range_and_default_draw_is_uniform():
    """train.sigma_sampling: log_uniform is t ~ U(eps, 1) exactly as before; log_normal puts log sigma
    around its mean, truncated to the SDE's range, on the same generator advance."""
    from lvdiffusor.diffusion.batching import PaddedScenes

    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    loss = DSMLoss(sde, eps=1e-3)
    n = 20_000
    b = PaddedScenes(torch.zeros(n, 2, 2), torch.ones(n, 2, 2), torch.zeros(n, 2, dtype=torch.long),
                     torch.ones(n, 2, dtype=torch.bool), np.full(n, 2), torch.ones(n, 2, dtype=torch.long))
    t, _ = loss.draw(b, torch.Generator().manual_seed(0))
    u = torch.rand(n, generator=torch.Generator().manual_seed(0))
    assert torch.equal(t, u * (1.0 - 1e-3) + 1e-3)
    t, z = loss.draw(b, torch.Generator().manual_seed(0), log_normal=(-1.2, 1.2))
    assert float(t.min()) >= 1e-3 and float(t.max()) <= 1.0 and z.shape == (n, 2, 2)
    log_sigma = sde.sigma(t).log()
    assert float(log_sigma.median()) == pytest.approx(-1.2, abs=0.05)  # the truncation moves it by 0.01
    assert 0.6 < float(((log_sigma > math.log(0.1)) & (log_sigma < 0.0)).float().mean()) < 0.72  # uniform: 0.37


def test_train_block_names_a_bad_noise_level_setting(train_block):
    from lvdiffusor.diffusion.train import TrainConfig, TrainConfigError

    assert TrainConfig.from_mapping(train_block(sigma_sampling="log_normal")).sigma_sampling == "log_normal"
    for key, bad in (("sigma_sampling", "edm"), ("log_sigma_std", 0.0), ("log_sigma_mean", "low")):
        with pytest.raises(TrainConfigError, match=rf"train\.{key}"):
            TrainConfig.from_mapping(train_block(**{key: bad}))


@pytest.fixture(scope="module")
def toy_result(dinner, train_block):
    cfg = dict(SMALL, hidden=64, category_embedding=16, time_embedding=32)
    return train_model(_toy(256, 0, "t"), _toy(32, 1, "v"), domain=dinner.name, categories=dinner.categories,
                       workspace=dinner.ws, max_objects=dinner.max_objects, model_cfg=cfg,
                       train_cfg=train_block(epochs=300, steps=10**6, batch_size=64, lr=1e-3, warmup_steps=50,
                                             ema_decay=0.99, num_threads=1, val_every_steps=20, patience_steps=0),
                       seed=0, device="cpu")


def test_loss_falls_on_toy_set(toy_result):
    h = toy_result.history
    assert h[-1]["val_loss"] < 0.5 * h[0]["val_loss"]
    assert np.mean([r["train_loss"] for r in h[-10:]]) < 0.6 * np.mean([r["train_loss"] for r in h[:3]])


@pytest.mark.parametrize("solver", ["heun", "dpm2", "rk45"])
def test_sampler_recovers_fixed_offset(toy_result, solver):
    query = [Scene("q", [SceneObject("plate", 0.26, 0.26), SceneObject("fork", 0.03, 0.18)])]
    goals = draw_goals(toy_result.model, query, 100, solver,
                       sampler_block(solver, **({"rtol": 1e-4, "atol": 1e-4} if solver == "rk45" else {})), seed=3)
    off = goals.positions[0][:, 1] - goals.positions[0][:, 0]
    assert np.abs(off.mean(0) - [-0.2, 0.0]).max() < 0.02
    assert np.median(np.linalg.norm(off - [-0.2, 0.0], axis=1)) < 0.03
    # the plate keeps the spread of its training positions (x ~ U(-0.2, 0.2): std 0.115)
    assert 0.06 < goals.positions[0][:, 0, 0].std() < 0.18


def test_temperature_narrows_the_spread_and_keeps_the_relations(toy_result):
    """The prior's noise scaled by the temperature: below 1 the plate's positions spread less and
    the fork keeps its offset; 1 is the model's own distribution."""
    query = [Scene("q", [SceneObject("plate", 0.26, 0.26), SceneObject("fork", 0.03, 0.18)])]
    plain = draw_goals(toy_result.model, query, 100, "heun", sampler_block("heun", temperature=1.0), seed=3).positions[0]
    cold = draw_goals(toy_result.model, query, 100, "heun", sampler_block("heun", temperature=0.1), seed=3).positions[0]
    assert cold[:, 0, 0].std() < 0.3 * plain[:, 0, 0].std()
    off = cold[:, 1] - cold[:, 0]
    assert np.abs(off.mean(0) - [-0.2, 0.0]).max() < 0.02
    for bad in (0.0, -1.0, 2.5):
        with pytest.raises(ValueError, match="sampler.temperature"):
            draw_goals(toy_result.model, query, 2, "heun", sampler_block("heun", temperature=bad), seed=3)


def test_every_solver_gives_finite_goals_inside_the_workspace(dinner):
    torch.manual_seed(0)
    model = new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects, SMALL, "cpu")
    scenes = synthetic_scenes(dinner, 4, seed=5)
    options = {"rk45": {"rtol": 1e-3, "atol": 1e-3}, "euler": {"steps": 20}, "heun": {"steps": 6}, "dpm2": {"steps": 6}}
    assert set(SOLVERS) == set(options)
    for name, opts in options.items():
        out = sample_goals(model, scenes, 3, name, sampler_block(name, **opts), seed=0)
        for scene, xy in zip(scenes, out):
            assert xy.shape == (3, len(scene), 2) and np.isfinite(xy).all()
            for layout in xy:
                assert all(dinner.ws.contains(o) for o in scene.with_positions(layout).objects), name
    a = sample_goals(model, scenes, 2, "heun", sampler_block("heun", steps=4), seed=1)
    b = sample_goals(model, scenes, 2, "heun", sampler_block("heun", steps=4), seed=1)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_synthetic_layouts_keep_the_rules(dinner, office):
    for domain in (dinner, office):
        scenes = synthetic_scenes(domain, 50, seed=0)
        assert np.mean([is_functional(s, domain) for s in scenes]) > 0.8


def test_model_file_round_trip_with_weights_only(tmp_path, dinner):
    torch.manual_seed(0)
    model = new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects, SMALL, "cpu")
    path = tmp_path / "m.pt"
    save_model(path, model)
    rec = torch.load(path, weights_only=True)
    assert rec["domain"] == dinner.name and rec["categories"] == dinner.categories
    assert rec["normalisation"]["half_extent"] == [0.45, 0.3] and rec["model"] == SMALL
    back = load_model(path, device="cpu")
    assert back.max_objects == dinner.max_objects and back.workspace == dinner.ws
    x, t, s, c, m = _batch()
    with torch.no_grad():
        assert torch.equal(back.score_net(x, t, s, c, m), model.score_net(x, t, s, c, m))
    assert not list(tmp_path.glob(".m.pt*"))  # no temp file left behind
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ModelFileError, match="m.pt"):
        load_model(path)
    with pytest.raises(ModelFileError, match="not found"):
        load_model(tmp_path / "none.pt")
    torch.save({"weights": {}}, tmp_path / "other.pt")
    with pytest.raises(ModelFileError, match="not an LVDiffusor goal model"):
        load_model(tmp_path / "other.pt")


@pytest.mark.parametrize("batching", ["random", "by_size"])
def test_resume_equals_straight_training(tmp_path, dinner, train_block, batching):
    scenes, val = synthetic_scenes(dinner, 40, 0), synthetic_scenes(dinner, 8, 1, "v")
    common = {"domain": dinner.name, "categories": dinner.categories, "workspace": dinner.ws,
              "max_objects": dinner.max_objects, "model_cfg": SMALL, "seed": 3, "device": "cpu"}
    cfg = train_block(batch_size=16, warmup_steps=5, num_threads=1, val_every_steps=1, patience_steps=0, steps=10**6,
                      batching=batching)
    straight = train_model(scenes, val, train_cfg={**cfg, "epochs": 4}, out_path=tmp_path / "a.pt", **common)
    train_model(scenes, val, train_cfg={**cfg, "epochs": 2}, out_path=tmp_path / "b.pt", **common)
    resumed = train_model(scenes, val, train_cfg={**cfg, "epochs": 4}, out_path=tmp_path / "b.pt",
                          resume=True, **common)
    assert resumed.metrics["steps"] == straight.metrics["steps"] == 12
    for a, b in zip(straight.history, resumed.history):
        assert a["train_loss"] == pytest.approx(b["train_loss"], rel=1e-5)
        assert a["val_loss"] == pytest.approx(b["val_loss"], rel=1e-5)
    for k, v in straight.model.score_net.state_dict().items():
        assert torch.allclose(v, resumed.model.score_net.state_dict()[k], atol=1e-6), k
    with pytest.raises(ModelFileError, match="nothing to resume"):
        train_model(scenes, val, train_cfg=cfg, out_path=tmp_path / "c.pt", resume=True, **common)


def test_batching_by_size_sees_every_scene_once_per_epoch_in_batches_of_one_size(tmp_path, dinner, train_block):
    from lvdiffusor.diffusion.train import TrainConfig, TrainingRun

    scenes = synthetic_scenes(dinner, 150, 0)
    counts = np.array([len(s) for s in scenes])
    assert len(set(counts)) >= 4  # the test means something only with several sizes
    model = new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects, SMALL, "cpu")
    cfg = TrainConfig.from_mapping(train_block(batch_size=16, batching="by_size"))
    run = TrainingRun(model, scenes, [], cfg, seed=5)
    orders = [run._epoch_order() for _ in range(3)]
    for order in orders:
        assert sorted(order) == list(range(len(scenes)))  # every scene once
        sizes = [counts[order[k:k + 16]] for k in range(0, len(order), 16)]
        # batches pad to their own largest count; sorted, a full batch mixes at most two counts
        # (one wraps from the largest to the smallest), where random batches nearly always hold the largest
        mixed = sum(len(set(b)) > 2 for b in sizes[:-1])
        assert mixed <= 1 and len(sizes[-1]) == len(scenes) % 16
        padded = sum(b.max() ** 2 * len(b) for b in sizes)
        assert padded < 0.75 * len(scenes) * counts.max() ** 2
    assert not np.array_equal(orders[0], orders[1])  # a new order every epoch
    random_cfg = TrainConfig.from_mapping(train_block(batch_size=16, batching="random"))
    first = TrainingRun(model, scenes, [], random_cfg, seed=5)._epoch_order()
    assert np.array_equal(first, torch.randperm(len(scenes), generator=torch.Generator().manual_seed(5)).numpy())
    # a checkpoint of one batching does not resume with the other
    common = {"domain": dinner.name, "categories": dinner.categories, "workspace": dinner.ws,
              "max_objects": dinner.max_objects, "model_cfg": SMALL, "seed": 3, "device": "cpu"}
    small = train_block(batch_size=16, num_threads=1, val_every_steps=1, steps=2, batching="random")
    train_model(scenes[:40], [], train_cfg=small, out_path=tmp_path / "r.pt", **common)
    with pytest.raises(ModelFileError, match="batching"):
        train_model(scenes[:40], [], train_cfg={**small, "batching": "by_size", "steps": 4}, out_path=tmp_path / "r.pt",
                    resume=True, **common)


def test_nan_guard_stops_with_a_clear_message(dinner, train_block):
    # Finite in the dataset, but the squared residual of a layout 1e30 m wide overflows float32.
    scenes = [s.with_positions(s.positions() * 1e30) for s in synthetic_scenes(dinner, 16, 0)]
    with pytest.raises(TrainingDiverged, match=r"diverged: the loss is (nan|inf) at step \d+; lower train.lr"):
        train_model(scenes, [], domain=dinner.name, categories=dinner.categories, workspace=dinner.ws,
                    max_objects=dinner.max_objects, model_cfg=SMALL,
                    train_cfg=train_block(epochs=3, num_threads=1, val_every_steps=1),
                    seed=0, device="cpu")


def test_keeps_the_best_weights_and_stops_on_the_plateau(tmp_path, dinner, monkeypatch, train_block):
    from lvdiffusor.diffusion import train as train_module

    scripted = iter([3.0, 2.0, 2.5, 2.6, 2.7, 2.8, 2.9])
    monkeypatch.setattr(train_module.TrainingRun, "validate", lambda self: next(scripted))
    scenes = synthetic_scenes(dinner, 32, 0)  # 2 steps per epoch
    res = train_model(scenes, synthetic_scenes(dinner, 4, 1, "v"), domain=dinner.name,
                      categories=dinner.categories, workspace=dinner.ws, max_objects=dinner.max_objects,
                      model_cfg=SMALL, seed=0, device="cpu", out_path=tmp_path / "m.pt",
                      train_cfg=train_block(epochs=50, batch_size=16, val_every_steps=2, patience_steps=6,
                                            num_threads=1, steps=10**6))
    assert res.metrics["stopped_by"] == "plateau" and res.metrics["steps"] == 10
    assert res.metrics["best_step"] == 4 and res.metrics["val_loss"] == 2.0
    assert res.metrics["final_val_loss"] == 2.7  # rounds at steps 2, 4, ..., 10: 6 steps past the best
    rec = torch.load(tmp_path / "m.pt", weights_only=True)
    state = rec["train_state"]
    for k, v in rec["weights"].items():
        assert torch.equal(v, state["best_weights"][k])
    assert any(not torch.equal(v, state["ema"][k]) for k, v in rec["weights"].items())
    assert all(torch.equal(v, res.model.score_net.state_dict()[k]) for k, v in rec["weights"].items())


def test_orthogonal_prior_draws_are_orthogonal_and_each_a_gaussian_draw():
    """Within a scene the K draws are orthogonal (in blocks of the layout's dimension 2n), padded
    objects get none, and each draw alone is N(0, sigma^2 I): its coordinates have the normal's
    variance, no correlation and kurtosis 3, so every goal is still a draw of the model."""
    from lvdiffusor.diffusion.goals import orthogonal_prior

    gen = torch.Generator().manual_seed(0)
    counts = np.repeat([3, 9], 10)  # rows: 10 samples of a 3-object scene, then of a 9-object one
    x = orthogonal_prior(5.0, counts, 10, 9, gen).double()
    assert x.shape == (20, 9, 2) and float(x[:10, 3:].abs().max()) == 0.0
    for rows in (x[:6, :3], x[6:10, :3], x[10:20]):  # 3 objects: blocks of 6 and 4 draws in R^6
        v = rows.reshape(len(rows), -1)
        gram = v @ v.T
        assert float((gram - torch.diag(torch.diagonal(gram))).abs().max()) < 1e-3 * float(torch.diagonal(gram).min())
    many = orthogonal_prior(1.0, np.repeat([4], 10 * 3000), 10, 4, gen).double().reshape(-1, 8)  # blocks of 8 and 2
    assert float(many.mean(0).abs().max()) < 0.03
    assert float((torch.cov(many.T) - torch.eye(8)).abs().max()) < 0.04
    kurtosis = (many**4).mean(0) / (many**2).mean(0) ** 2
    assert float((kurtosis - 3.0).abs().max()) < 0.15


def test_orthogonal_prior_keeps_the_relations_and_a_bad_prior_is_named(toy_result):
    """Orthogonal draws give the goals of independent ones in distribution (2 objects: blocks of 4
    orthogonal draws): the same fork-plate offset and the same spread, over 1,000 goals each."""
    query = [Scene("q", [SceneObject("plate", 0.26, 0.26), SceneObject("fork", 0.03, 0.18)])]
    iid, ortho = (np.concatenate([draw_goals(toy_result.model, query, 100, "heun", sampler_block("heun", prior=prior),
                                             seed=seed)
                                  .positions[0] for seed in range(10)]) for prior in ("iid", "orthogonal"))
    assert not np.allclose(ortho, iid)
    off_iid, off = iid[:, 1] - iid[:, 0], ortho[:, 1] - ortho[:, 0]
    assert np.abs(off.mean(0) - off_iid.mean(0)).max() < 0.01  # standard error of the difference: ~0.0035
    assert np.median(np.linalg.norm(off - [-0.2, 0.0], axis=1)) < 0.03
    assert 0.9 < ortho[:, 0, 0].std() / iid[:, 0, 0].std() < 1.1  # the plate's spread
    with pytest.raises(ValueError, match="sampler.prior"):
        draw_goals(toy_result.model, query, 2, "heun", sampler_block("heun", prior="sobol"), seed=3)


def test_sampler_block_names_a_bad_prior(params):
    from omegaconf import OmegaConf

    from lvdiffusor.diffusion.config import DiffusionConfigError
    from lvdiffusor.diffusion.sampler_config import load_sampler_config

    block = OmegaConf.to_container(params.sampler)
    assert load_sampler_config(block).prior == block["prior"] == "orthogonal"
    with pytest.raises(DiffusionConfigError, match=r"sampler\.prior"):
        load_sampler_config({**block, "prior": "sobol"})


def test_sampler_block_names_a_bad_temperature(params):
    from omegaconf import OmegaConf

    from lvdiffusor.diffusion.config import DiffusionConfigError
    from lvdiffusor.diffusion.sampler_config import load_sampler_config

    block = OmegaConf.to_container(params.sampler)
    assert load_sampler_config(block).temperature == block["temperature"]
    for bad in (0.0, 3.0, "warm"):
        with pytest.raises(DiffusionConfigError, match=r"sampler\.temperature"):
            load_sampler_config({**block, "temperature": bad})
    with pytest.raises(DiffusionConfigError, match=r"sampler\.temperature"):
        load_sampler_config({k: v for k, v in block.items() if k != "temperature"})
