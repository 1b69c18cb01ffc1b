"""The yaw in the model's state (orientation part 2, issue 31): padding, the network, the loss,
the model file, guidance on turned boxes, and a small model that learns headings."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from test_diffusion import SMALL, sampler_block

from lvdiffusor.diffusion import DSMLoss, ModelFileError, draw_goals, load_model, new_model, pad_scenes, save_model
from lvdiffusor.diffusion.guidance import CollisionGuidance
from lvdiffusor.diffusion.pose import ORDERS, yaw_of_state
from lvdiffusor.diffusion.sampler_config import GuidanceConfig
from lvdiffusor.geometry import angular_distance, fold_yaw, overlap_area
from lvdiffusor.scene import Scene, SceneObject, Workspace

CATEGORIES = ["plate", "fork", "cup"]
SYMMETRIES = {"plate": "full", "fork": "pi", "cup": "none"}
ORDER = [ORDERS[SYMMETRIES[c]] for c in CATEGORIES]  # 0, 2, 1
HALF = (0.45, 0.3)
WS = Workspace(0.9, 0.6)


def _scene(sid="s", fork_yaw=0.3, cup_yaw=1.0, x=0.0):
    return Scene(sid, [SceneObject("plate", 0.26, 0.26, x, 0.0, yaw=0.7),
                       SceneObject("fork", 0.03, 0.18, x - 0.2, 0.0, yaw=fork_yaw),
                       SceneObject("cup", 0.10, 0.08, x + 0.2, 0.05, yaw=cup_yaw)])


@pytest.mark.parametrize("orientation", ["embedded", "wrapped"])
def test_the_state_holds_k_yaw_and_a_round_object_has_none(orientation):
    b = pad_scenes([_scene(fork_yaw=0.3 + math.pi)], CATEGORIES, HALF, 4, True, orientation=orientation, orders=ORDER)
    assert b.x.shape == (1, 3, 2 + {"embedded": 2, "wrapped": 1}[orientation])
    assert b.orders[0].tolist() == ORDER
    # sizes are the objects' own: the yaw is in the state, not in a footprint
    assert b.sizes[0, 2].tolist() == pytest.approx([0.10 / 0.45, 0.08 / 0.3])
    assert b.x[0, 0, 2:].abs().max() == 0  # the plate is round: no yaw coordinates
    yaw = yaw_of_state(b.x[0, :, 2:].double(), b.orders[0], orientation)
    # the fork turned end for end is the same fork: its k yaw is 2 (0.3 + pi), read back as 0.3
    assert yaw.tolist() == pytest.approx([0.0, 0.3, 1.0], abs=1e-6)
    live = b.state_mask()[0]
    assert live[:, :2].all() and live[0, 2:].abs().max() == 0 and live[1:, 2:].all()


def test_a_position_only_state_is_the_one_before():
    b = pad_scenes([_scene()], CATEGORIES, HALF, 4, True, orientation="none", orders=ORDER)
    assert b.x.shape == (1, 3, 2)
    assert b.sizes[0, 2].tolist() != pytest.approx([0.10 / 0.45, 0.08 / 0.3])  # the footprint of the turned cup


@pytest.mark.parametrize("orientation", ["embedded", "wrapped"])
def test_the_network_gives_a_round_object_no_yaw_score_and_the_loss_ignores_it(orientation):
    torch.manual_seed(0)
    model = new_model("t", CATEGORIES, WS, 4, dict(SMALL, orientation=orientation), "cpu", symmetries=SYMMETRIES)
    batch = model.encode([_scene(), _scene("b", x=0.1)], require_positions=True)
    t = torch.full((2,), 0.5)
    score = model.score_net(batch.x + 0.3, t, batch.sizes, batch.categories, batch.mask)
    assert score.shape == batch.x.shape
    assert score[:, 0, 2:].abs().max() == 0 and score[:, 1:, 2:].abs().min() > 0
    loss = DSMLoss(model.sde, eps=1e-3)
    t, z = loss.draw(batch, torch.Generator().manual_seed(1))
    assert z[:, 0, 2:].abs().max() == 0 and z[:, 1:, 2:].abs().min() > 0
    assert math.isfinite(float(loss(model.score_net, batch, t, z).detach()))


def test_a_yaw_model_needs_every_symmetry_and_an_old_model_file_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no symmetry for 'cup'"):
        new_model("t", CATEGORIES, WS, 4, dict(SMALL, orientation="embedded"), "cpu",
                  symmetries={"plate": "full", "fork": "pi"})
    with pytest.raises(ValueError, match="model.orientation: 'turned' is not one of none, embedded, wrapped"):
        new_model("t", CATEGORIES, WS, 4, dict(SMALL, orientation="turned"), "cpu", symmetries=SYMMETRIES)
    torch.manual_seed(0)
    model = new_model("t", CATEGORIES, WS, 4, dict(SMALL, orientation="embedded"), "cpu", symmetries=SYMMETRIES)
    path = tmp_path / "m.pt"
    save_model(path, model)
    back = load_model(path, "cpu")
    assert back.orientation == "embedded" and back.symmetries == SYMMETRIES and back.orders == ORDER
    rec = torch.load(path, weights_only=True)
    old = dict(rec, version=2)
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(ModelFileError, match=r"version 2, this code reads 4 \(a model of positions only.*retrain it"):
        load_model(tmp_path / "old.pt", "cpu")
    torch.save({k: v for k, v in dict(rec, version=3).items() if k != "function"}, tmp_path / "v3.pt")
    with pytest.raises(ModelFileError, match=r"version 3, this code reads 4 \(from before model files said which "
                                             r"functions.*retrain it"):
        load_model(tmp_path / "v3.pt", "cpu")
    torch.save(dict(rec, symmetries={"plate": "full"}), tmp_path / "nosym.pt")
    with pytest.raises(ModelFileError, match="nosym.pt: model file field 'symmetries': no symmetry for 'fork'"):
        load_model(tmp_path / "nosym.pt", "cpu")
    torch.save(dict(rec, symmetries=dict(SYMMETRIES, cup="pi")), tmp_path / "other.pt")
    with pytest.raises(ModelFileError, match="weights.orders"):
        load_model(tmp_path / "other.pt", "cpu")


def test_guidance_parts_turned_boxes_and_leaves_their_yaw():
    # two forks crossed at the same spot: as upright boxes they would be parted along x by their
    # widths; turned, the push follows their own axes and leaves them apart as turned boxes
    scene = Scene("x", [SceneObject("fork", 0.03, 0.18, 0.0, 0.0, yaw=0.6), SceneObject("fork", 0.03, 0.18, 0.02, 0.0, yaw=0.6)])
    batch = pad_scenes([scene], CATEGORIES, HALF, 4, True, orientation="embedded", orders=ORDER)
    cfg = GuidanceConfig(weight=1.0, sigma_start=1.0, sigma_full=0.1, iterations=20, tolerance=0.0, clearance=0.0, inset=0.0,
                         support=False)
    guide = CollisionGuidance(cfg, batch, HALF, torch.zeros(3, 3, dtype=torch.bool))
    out = guide.project(batch.x.clone(), torch.ones(1))
    assert torch.equal(out[..., 2:], batch.x[..., 2:])
    xy = out[0, :, :2].double().numpy() * np.array(HALF)
    sizes = scene.sizes()
    assert overlap_area(xy[:1], sizes[:1], [0.6], xy[1:], sizes[1:], [0.6])[0] < 1e-6
    # parallel boxes part across their long axes: a shift of about a width, not of the 0.18 m length
    assert np.linalg.norm(xy[1] - xy[0]) < 0.06


@pytest.mark.parametrize("orientation", ["embedded", "wrapped"])
def test_a_small_batch_projects_in_numpy_as_the_torch_loop_does(orientation, monkeypatch):
    """One goal's projection runs in numpy (separating_axes.DensePairs, for speed); a batch past
    DENSE_PAIRS runs the torch loop. Forced down either path, a crowded batch of turned boxes (the
    padded slots included, some scenes settling early) gives the same layouts to float32 rounding,
    and leaves every yaw coordinate as it was."""
    from lvdiffusor.diffusion import separating_axes

    rng = np.random.default_rng(3)
    scenes = []
    for k in range(3):
        objs = [SceneObject("plate", 0.26, 0.26, rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05), yaw=0.0),
                SceneObject("fork", 0.03, 0.18, rng.uniform(-0.15, 0.15), 0.0, yaw=rng.uniform(-3, 3)),
                SceneObject("cup", 0.10, 0.08, rng.uniform(-0.15, 0.15), 0.05, yaw=rng.uniform(-3, 3))]
        if k == 1:  # one scene apart already: it settles at once
            objs = [o.moved(-0.3 + 0.3 * m, 0.1 * (m - 1)) for m, o in enumerate(objs)]
        scenes.append(Scene(f"s{k}", objs[: 2 + k % 2]))
    batch = pad_scenes(scenes, CATEGORIES, HALF, 4, True, orientation=orientation, orders=ORDER)
    cfg = GuidanceConfig(weight=1.2, sigma_start=1.0, sigma_full=0.1, iterations=12, tolerance=0.0, clearance=0.002, inset=0.01,
                         support=False)
    weight = torch.tensor([1.2, 0.7, 1.0])

    def projected(dense_pairs: int) -> torch.Tensor:
        monkeypatch.setattr(separating_axes, "DENSE_PAIRS", dense_pairs)
        guide = CollisionGuidance(cfg, batch, HALF, torch.zeros(3, 3, dtype=torch.bool))
        return guide.project(batch.x.clone(), weight)

    small, large = projected(10**6), projected(0)
    assert not torch.equal(small[..., :2], batch.x[..., :2])  # it did part something
    assert torch.equal(small[..., 2:], batch.x[..., 2:]) and torch.equal(large[..., 2:], batch.x[..., 2:])
    assert torch.allclose(small, large, atol=2e-6, rtol=0)


def _crowded_turned_batch(orientation):
    rng = np.random.default_rng(5)
    scenes = [Scene(f"s{k}", [SceneObject("plate", 0.26, 0.26, rng.uniform(-0.05, 0.05), 0.0),
                              SceneObject("fork", 0.03, 0.18, rng.uniform(-0.1, 0.1), 0.0, yaw=rng.uniform(-3, 3)),
                              SceneObject("cup", 0.10, 0.08, rng.uniform(-0.1, 0.1), 0.05, yaw=rng.uniform(-3, 3))])
              for k in range(3)]
    return pad_scenes(scenes, CATEGORIES, HALF, 4, True, orientation=orientation, orders=ORDER)


def test_a_small_batchs_guided_score_in_numpy_is_the_torch_one(monkeypatch):
    """guided_score takes a small batch of turned boxes through CollisionGuidance.dense_score (the
    arithmetic around the projection in numpy); forced down the torch loop, the same states and
    network scores give the same guided score, on the ramp and at full weight, and above
    sigma_start the network's own score, untouched."""
    from lvdiffusor.diffusion import separating_axes
    from lvdiffusor.diffusion.guidance import guided_score
    from lvdiffusor.diffusion.sde import VESDE

    batch = _crowded_turned_batch("embedded")
    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    cfg = GuidanceConfig(weight=1.5, sigma_start=2.0, sigma_full=0.2, iterations=16, tolerance=1e-5,
                         clearance=0.002, inset=0.01, support=False)
    net = torch.randn(batch.x.shape, generator=torch.Generator().manual_seed(0)) * 0.1
    x = batch.x.clone()

    def scored(dense_pairs, sigma):
        monkeypatch.setattr(separating_axes, "DENSE_PAIRS", dense_pairs)
        guide = CollisionGuidance(cfg, batch, HALF, torch.zeros(3, 3, dtype=torch.bool))
        t = sde.t_of_sigma(torch.full((3,), sigma))
        return guided_score(lambda x, t: net, sde, guide, None)(x, t)

    for sigma in (0.6, 0.1):  # on the ramp, and at full weight
        small, large = scored(10**6, sigma), scored(0, sigma)
        assert not torch.allclose(small, net)  # the projection moved the estimate
        assert torch.allclose(small, large, atol=1e-5 / sigma**2, rtol=0)
    assert torch.equal(scored(10**6, 3.0), net)


def test_a_scene_settles_once_its_steps_fall_below_the_tolerance(monkeypatch):
    """At a weight below 1 an overlap shrinks by a factor each step and never reaches 0, so with
    tolerance 0 every scene steps all `iterations` times. With a tolerance a scene stops once its
    largest step is no more than that: in fewer steps, at a layout within a few tolerances of the
    one at tolerance 0, and alike down both paths (numpy for a small batch, the torch loop)."""
    from lvdiffusor.diffusion import separating_axes

    batch = _crowded_turned_batch("embedded")
    pushes = {"n": 0}
    push = separating_axes.DensePairs.push

    def counted(self, p):
        pushes["n"] += 1
        return push(self, p)

    monkeypatch.setattr(separating_axes.DensePairs, "push", counted)

    def projected(tolerance, dense_pairs=10**6):
        monkeypatch.setattr(separating_axes, "DENSE_PAIRS", dense_pairs)
        pushes["n"] = 0
        cfg = GuidanceConfig(weight=0.5, sigma_start=1.0, sigma_full=0.1, iterations=60, tolerance=tolerance,
                             clearance=0.002, inset=0.01, support=False)
        guide = CollisionGuidance(cfg, batch, HALF, torch.zeros(3, 3, dtype=torch.bool))
        return guide.project(batch.x.clone(), torch.full((3,), 0.5)), pushes["n"]

    exact, steps = projected(0.0)
    settled, fewer = projected(1e-4)
    assert steps == 60 and fewer < 40
    gap = ((settled - exact)[..., :2] * torch.tensor(HALF)).abs().max()  # metres
    assert 0 < gap < 5e-4
    assert torch.allclose(projected(1e-4, 0)[0], settled, atol=2e-6, rtol=0)


def _turned_toy(n, seed, prefix):
    """The fork 0.2 m left of the plate and turned 0.3 rad (either end first); the cup 0.2 m right,
    its handle at yaw 1.0 or -2.0, half and half."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        x, y = rng.uniform(-0.15, 0.15), rng.uniform(-0.08, 0.08)
        fork = 0.3 + rng.normal(0, 0.02) + (math.pi if rng.random() < 0.5 else 0.0)
        cup = (1.0 if k % 2 else -2.0) + rng.normal(0, 0.02)
        out.append(Scene(f"{prefix}{k}", [SceneObject("plate", 0.26, 0.26, x, y, yaw=rng.uniform(-3, 3)),
                                          SceneObject("fork", 0.03, 0.18, x - 0.2, y, yaw=fork),
                                          SceneObject("cup", 0.10, 0.08, x + 0.2, y, yaw=cup)]))
    return out


@pytest.fixture(scope="module", params=["embedded", "wrapped"])
def turned_model(request, train_block):
    from lvdiffusor.diffusion import train_model

    cfg = dict(SMALL, hidden=64, category_embedding=16, time_embedding=32, orientation=request.param)
    res = train_model(_turned_toy(256, 0, "t"), _turned_toy(32, 1, "v"), domain="t", categories=CATEGORIES,
                      workspace=WS, max_objects=4, model_cfg=cfg, symmetries=SYMMETRIES,
                      train_cfg=train_block(epochs=300, steps=10**6, batch_size=64, lr=1e-3, warmup_steps=50,
                                            ema_decay=0.99, num_threads=1, val_every_steps=20, patience_steps=0),
                      seed=0, device="cpu")
    return res.model


# The cup's median heading error that each orientation stays under on this toy: its two headings
# lie 3 rad apart, nearly a half turn, which the wrapped noise learns loosely (measured at 1.0 and
# 25 degrees for embedded and wrapped, with the fork at 1.1 and 1.9 degrees, heun and rk45 alike).
CUP_MEDIAN_DEG = {"embedded": 8.0, "wrapped": 40.0}


def test_a_small_model_learns_headings_modulo_their_symmetry(turned_model):
    """The fork's heading modulo a half turn, the cup's two headings both (neither one averaged
    into a heading between them), the plate none; the offsets as a position-only model learns them."""
    query = [Scene("q", [SceneObject("plate", 0.26, 0.26), SceneObject("fork", 0.03, 0.18),
                         SceneObject("cup", 0.10, 0.08)])]
    goals = draw_goals(turned_model, query, 100, "heun", sampler_block("heun"), seed=3)
    yaw = goals.yaws[0]
    assert yaw.shape == (100, 3)
    assert np.all(yaw[:, 0] == 0.0)  # round: no yaw
    assert np.allclose(fold_yaw(yaw[:, 1], "pi"), yaw[:, 1]) and np.allclose(fold_yaw(yaw[:, 2], "none"), yaw[:, 2])
    fork_err = angular_distance(yaw[:, 1], 0.3, "pi")
    assert np.median(fork_err) < math.radians(5)
    cup_err = np.minimum(angular_distance(yaw[:, 2], 1.0, "none"), angular_distance(yaw[:, 2], -2.0, "none"))
    assert np.median(cup_err) < math.radians(CUP_MEDIAN_DEG[turned_model.orientation])
    near_one = angular_distance(yaw[:, 2], 1.0, "none") < 0.5
    assert 0.2 < near_one.mean() < 0.8  # both headings, in about their share
    off = goals.positions[0][:, 1] - goals.positions[0][:, 0]
    assert np.median(np.linalg.norm(off - [-0.2, 0.0], axis=1)) < 0.03


def test_goal_yaws_of_a_position_only_model_are_the_scenes_own(tmp_path):
    torch.manual_seed(0)
    model = new_model("t", CATEGORIES, WS, 4, SMALL, "cpu", symmetries=SYMMETRIES)
    goals = draw_goals(model, [_scene(fork_yaw=0.25)], 3, "euler", sampler_block("euler", steps=5), seed=0)
    assert goals.yaws[0].tolist() == [[0.7, 0.25, 1.0]] * 3
