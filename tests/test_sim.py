"""pybullet execution (issue 6): ordering, goal collisions, pick-and-place, stacking, failures,
determinism and memory. Every episode here is small so the file stays fast."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from lvdiffusor.domains import WorkspaceSpec
from lvdiffusor.scene import Scene, SceneObject
from lvdiffusor.sim import (
    GoalError,
    free_place,
    goal_blockers,
    load_sim_config,
    reorder_containers_first,
    run_episode,
)
from lvdiffusor.sim.world import build_world


@pytest.fixture(scope="module")
def cfg(params):
    return load_sim_config(params.sim)


def _scene(*objs) -> Scene:
    return Scene("t", [SceneObject(c, w, h, x, y) for c, w, h, x, y in objs])


def test_containers_come_first(dinner):
    cats = ["fork", "cup", "plate", "saucer", "knife"]
    assert reorder_containers_first(cats, dinner) == [2, 3, 0, 1, 4]


def test_goal_collision_check_and_free_place(dinner, cfg):
    scene = _scene(("plate", 0.26, 0.26, -0.25, 0.0), ("glass", 0.08, 0.08, 0.2, 0.0),
                   ("fork", 0.03, 0.18, 0.35, 0.0))
    world = build_world(dinner, scene, cfg)
    try:
        before = [world.xy(k).copy() for k in range(3)]
        # The plate's goal covers the glass (0.2, 0) but not the fork at 0.35.
        assert goal_blockers(world, 0, (0.15, 0.0), [1, 2], cfg.planner.goal_clearance) == [1]
        assert goal_blockers(world, 0, (-0.2, 0.1), [1, 2], cfg.planner.goal_clearance) == []
        goal_box = (0.15 - 0.13, -0.13, 0.15 + 0.13, 0.13)
        place = free_place(world, 1, [goal_box], cfg.planner.free_place_step, cfg.planner.free_place_margin)
        assert place is not None
        # Clear of the goal box and of every object, inside the workspace.
        assert abs(place[0] - 0.15) >= 0.13 + 0.04 or abs(place[1]) >= 0.13 + 0.04
        assert np.all(np.abs(place) <= dinner.ws.half_extent - 0.04 + 1e-9)
        for k in (0, 2):
            o = world.objects[k]
            assert (abs(place[0] - world.xy(k)[0]) >= (o.width + 0.08) / 2
                    or abs(place[1] - world.xy(k)[1]) >= (o.height + 0.08) / 2)
        # Nothing moved: the check is done with shapes, not bodies.
        assert all(np.allclose(world.xy(k), before[k]) for k in range(3))
    finally:
        world.close()


def test_single_pick_and_place_within_tolerance(dinner, cfg):
    scene = _scene(("knife", 0.02, 0.21, 0.3, -0.1))
    r = run_episode(dinner, scene, [[-0.2, 0.1]], cfg)
    o = r.objects[0]
    assert o.success and o.reason is None
    assert o.error < cfg.success_tolerance / 4
    assert not o.knocked_over and not o.left_table
    assert r.steps < 3 * cfg.max_steps_per_action


def test_blocking_object_is_moved_away_first(dinner, cfg):
    # The plate's goal is where the napkin lies; the napkin is moved later, so it is in the way.
    scene = _scene(("plate", 0.26, 0.26, -0.25, 0.0), ("napkin", 0.14, 0.17, 0.2, 0.0))
    goal = [[0.2, 0.0], [-0.3, 0.05]]
    r = run_episode(dinner, scene, goal, cfg)
    assert r.objects[1].moved_away == 1
    assert r.objects[0].moved_away == 0
    assert all(o.success for o in r.objects), [o.reason for o in r.objects]


def test_cup_is_stacked_on_its_saucer_placed_first(dinner, cfg):
    scene = _scene(("cup", 0.11, 0.08, -0.25, 0.1), ("saucer", 0.14, 0.14, 0.25, -0.1))
    goal = [[0.1, 0.05], [0.1, 0.05]]
    r = run_episode(dinner, scene, goal, cfg)
    assert r.order == [1, 0]
    cup, saucer = r.objects
    assert cup.success and saucer.success, (cup, saucer)
    saucer_h = cfg.body("saucer").height
    cup_h = cfg.body("cup").height
    assert cup.final_z == pytest.approx(saucer_h + cup_h / 2, abs=0.004)


def test_goal_outside_workspace_is_rejected_before_execution(dinner, cfg):
    scene = _scene(("plate", 0.26, 0.26, 0.0, 0.0))
    with pytest.raises(GoalError, match=r"scene t: object 0 \(plate\).*outside"):
        run_episode(dinner, scene, [[0.4, 0.0]], cfg)


def test_unreachable_goal_fails_that_object_and_the_episode_goes_on(dinner, cfg):
    wide = dinner.model_copy(update={"workspace": WorkspaceSpec(width=4.0, height=0.6)})
    scene = _scene(("glass", 0.08, 0.08, 0.0, 0.1), ("fork", 0.03, 0.18, 0.2, 0.0))
    r = run_episode(wide, scene, [[1.8, 0.0], [-0.2, 0.0]], cfg)
    glass, fork = r.objects
    assert glass.reason == "unreachable_goal" and not glass.success
    assert fork.success


def test_a_goal_the_arm_cannot_set_down_at_is_refused_before_anything_moves(office, cfg):
    """A goal at the desk's front edge before the arm's base: with a tall lamp on the desk the
    transit height above it is high enough to reach, but no posture clear of the pedestal lowers
    the mouse there. The goal is refused before the mouse is picked (it was carried over, failed
    at the lowering and let go 2 cm short), so the mouse stays upright where it stood."""
    scene = _scene(("lamp", 0.12, 0.12, 0.45, 0.2), ("mouse", 0.06, 0.1, 0.3, 0.0))
    r = run_episode(office, scene, [[0.45, 0.2], [0.0, -0.35]], cfg)
    mouse = r.objects[1]
    assert mouse.reason == "unreachable_goal" and not mouse.success
    assert np.hypot(mouse.final_x - 0.3, mouse.final_y - 0.0) < 0.005 and not mouse.knocked_over


def test_physics_explosion_ends_the_episode_as_a_failure(dinner, cfg):
    # A speed bound no falling object can keep: the first check ends the episode, never a hang.
    strict = cfg.with_overrides(max_speed=1e-9)
    scene = _scene(("bowl", 0.16, 0.16, 0.0, 0.0))
    r = run_episode(dinner, scene, [[0.2, 0.1]], strict)
    assert r.exploded
    assert r.objects[0].reason == "physics_explosion" and not r.objects[0].success
    assert r.steps <= 24


def test_same_seed_gives_the_same_final_poses(dinner, cfg):
    scene = _scene(("plate", 0.26, 0.26, -0.25, 0.0), ("spoon", 0.04, 0.16, 0.2, 0.05))
    goal = [[0.05, 0.0], [0.3, -0.1]]
    a = run_episode(dinner, scene, goal, cfg, seed=3)
    b = run_episode(dinner, scene, goal, cfg, seed=3)
    assert np.array_equal(a.final_xy(), b.final_xy())
    assert a.steps == b.steps


def test_seed_draws_the_cluttered_start_when_poses_are_absent(dinner, cfg):
    scene = Scene("u", [SceneObject("plate", 0.26, 0.26), SceneObject("glass", 0.08, 0.08)])
    goal = [[0.0, 0.0], [0.3, 0.2]]
    a = run_episode(dinner, scene, goal, cfg, seed=1)
    b = run_episode(dinner, scene, goal, cfg, seed=1)
    c = run_episode(dinner, scene, goal, cfg, seed=2)
    assert np.array_equal(a.final_xy(), b.final_xy()) and a.steps == b.steps
    assert a.steps != c.steps  # another start, another motion
    assert a.success and c.success


def test_cluttered_starts_keep_turned_objects_apart(dinner, cfg):
    """Objects with a yaw and no pose (a refined scene of part 1's datasets) start apart as turned:
    the packing keeps the boxes around them apart, so the oriented overlap check never rejects
    the start it drew."""
    from lvdiffusor.sim.arrange import initial_arrangement
    from lvdiffusor.sim.episode import check_initial

    objs = [SceneObject("plate", 0.26, 0.26), SceneObject("napkin", 0.14, 0.18, yaw=0.6),
            SceneObject("fork", 0.03, 0.19, yaw=0.8), SceneObject("knife", 0.022, 0.22, yaw=-0.7),
            SceneObject("spoon", 0.04, 0.17, yaw=2.3), SceneObject("cup", 0.11, 0.08, yaw=-0.5),
            SceneObject("saucer", 0.14, 0.14), SceneObject("glass", 0.08, 0.08)]
    kept = cfg.with_overrides(arrangement={"random_yaw": False}).arrangement
    drawn = []
    for seed in range(40):
        start = initial_arrangement(Scene("t", objs), dinner, kept, seed)
        check_initial(dinner, start)
        assert [o.yaw for o in start.objects] == [o.yaw for o in objs]
        # At random yaws (the default), turned as drawn and folded by each one's symmetry.
        start = initial_arrangement(Scene("t", objs), dinner, cfg.arrangement, seed)
        check_initial(dinner, start)
        for o in start.objects:
            period = {"full": 0.0, "pi": np.pi, "none": 2 * np.pi}[dinner.symmetry(o.category)]
            assert (o.yaw == 0.0) if period == 0.0 else (-period / 2 <= o.yaw < period / 2)
        drawn.append([o.yaw for o in start.objects])
    drawn = np.array(drawn)
    round_ = [k for k, o in enumerate(objs) if dinner.symmetry(o.category) == "full"]
    turned = [k for k in range(len(objs)) if k not in round_]
    assert np.all(drawn[:, round_] == 0.0)
    # Spread over the circle: a uniform draw's standard deviation is period / sqrt(12).
    assert np.all(np.std(drawn[:, turned], axis=0) > 0.2)


def test_a_failed_grasp_fails_that_object_only(dinner, cfg, monkeypatch):
    from lvdiffusor.sim.suction import SuctionGripper

    scene = _scene(("plate", 0.26, 0.26, -0.25, 0.0), ("fork", 0.03, 0.18, 0.3, 0.0))
    touches = SuctionGripper._tip_touches

    def no_grip_on_plate(self, body):  # the suction cup never seals on the plate
        return False if body == self.world.objects[0].body else touches(self, body)

    monkeypatch.setattr(SuctionGripper, "_tip_touches", no_grip_on_plate)
    r = run_episode(dinner, scene, [[0.1, 0.0], [-0.3, 0.1]], cfg)
    plate, fork = r.objects
    assert plate.reason == "grasp_failed" and not plate.success
    assert plate.error == pytest.approx(0.35, abs=0.01)  # left where it was
    assert fork.success


def _rss_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads RSS from /proc")
def test_memory_is_flat_over_repeated_episodes(dinner, cfg):
    # Objects already at their goal: each episode builds, settles, measures and disconnects.
    scene = _scene(("plate", 0.26, 0.26, 0.0, 0.0), ("fork", 0.03, 0.18, -0.25, 0.0))
    goal = scene.positions()
    for _ in range(6):
        run_episode(dinner, scene, goal, cfg)
    start = _rss_kb()
    for _ in range(30):
        run_episode(dinner, scene, goal, cfg)
    grown_mb = (_rss_kb() - start) / 1024
    assert grown_mb < 6, f"RSS grew {grown_mb:.1f} MB over 30 episodes"
    # Every client was disconnected: a new one gets a low id again.
    c = p.connect(p.DIRECT)
    try:
        assert c < 4
    finally:
        p.disconnect(c)


def test_images_show_the_table_and_goals(dinner, cfg):
    scene = _scene(("plate", 0.26, 0.26, 0.0, 0.0))
    r = run_episode(dinner, scene, [[0.0, 0.0]], cfg, images=True)
    assert r.before.size == (cfg.render.width, round(cfg.render.width * 0.6 / 0.9))
    after = np.asarray(r.after)
    # The goal box is outlined in green (reached) over the table.
    assert (np.all(after == (40, 200, 60), axis=-1)).sum() > 100


def test_cli_rejects_bad_input_and_gui_without_display(tmp_path, monkeypatch, capsys):
    from lvdiffusor.cli import main

    bad = tmp_path / "s.json"
    bad.write_text(json.dumps({"scenes": [{"id": "s1", "objects": [{"category": "sofa", "width": 1, "height": 1}]}]}))
    assert main(["execute", "--domain", "dinner_vanilla", "--input", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "scene s1" in err and "sofa" in err and len(err.strip().splitlines()) == 1
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["execute", "--domain", "dinner_vanilla", "--input", str(bad), "--gui"]) == 2
    assert "--gui needs a display" in capsys.readouterr().err


def test_summary_counts_known_outcomes():
    from lvdiffusor.sim import EpisodeResult, ObjectOutcome, summarize

    def obj(success, reason=None, knocked=False, collisions=0):
        return ObjectOutcome("plate", 0, 0, 0, 0, 0.01, 0.0, 0.0, success, knocked, False, collisions, 0, reason,
                             "full", 0.0, 0.0, 0.0)

    a = EpisodeResult("a", [obj(True), obj(False, "unreachable_goal")], [0, 1], 100, 0.5, 2.0)
    b = EpisodeResult("b", [obj(True), obj(True, collisions=2)], [0, 1], 300, 1.5, 4.0)
    c = EpisodeResult("c", [obj(False, "knocked_over", knocked=True)], [0], 50, 0.2, 1.0, goal_overlaps=1)
    m = summarize([a, b, c], rejected={"d": "outside"})
    assert m["objects"] == 5 and m["success_rate"] == pytest.approx(0.6)
    assert m["scene_success_rate"] == pytest.approx(1 / 3)
    assert m["failures"] == {"knocked_over": 1, "unreachable_goal": 1}
    assert m["knocked_over"] == 1 and m["collisions"] == 2 and m["goal_overlaps"] == 1
    assert m["steps"] == 450 and m["rejected_scenes"] == 1
    assert m["median_episode_wall_s"] == 2.0 and m["episodes_per_minute"] == pytest.approx(30.0)
    assert m["per_scene"]["b"] == {"success_rate": 1.0, "success": True}


def test_overlapping_or_partial_initial_poses_are_rejected(dinner, cfg):
    from lvdiffusor.sim import InitialPoseError

    overlap = _scene(("plate", 0.26, 0.26, 0.0, 0.0), ("fork", 0.03, 0.18, 0.1, 0.0))
    with pytest.raises(InitialPoseError, match=r"objects 0 \(plate\) and 1 \(fork\) overlap"):
        run_episode(dinner, overlap, [[0.0, 0.0], [-0.3, 0.0]], cfg)
    partial = Scene("p", [SceneObject("plate", 0.26, 0.26, 0.0, 0.0), SceneObject("fork", 0.03, 0.18)])
    with pytest.raises(InitialPoseError, match=r"object 1 \(fork\) has no x, y"):
        run_episode(dinner, partial, [[0.0, 0.0], [-0.3, 0.0]], cfg)


def test_containers_first_is_a_stable_permutation(dinner):
    from hypothesis import given, settings
    from hypothesis import strategies as st

    bases = set(dinner.containers) | set(dinner.stacking.values())

    @settings(max_examples=60, deadline=None)
    @given(st.lists(st.sampled_from(dinner.categories), min_size=1, max_size=8))
    def check(cats):
        order = reorder_containers_first(cats, dinner)
        assert sorted(order) == list(range(len(cats)))
        kinds = [cats[i] in bases for i in order]
        assert kinds == sorted(kinds, reverse=True)  # every container before every other object
        firsts = [i for i in order if cats[i] in bases]
        rest = [i for i in order if cats[i] not in bases]
        assert firsts == sorted(firsts) and rest == sorted(rest)  # otherwise the order is kept

    check()


def test_ik_refuses_postures_that_reach_into_the_pedestal(dinner, cfg):
    """A target near the arm's own base, low over the table, is solved by IK only with the wrist
    in the pedestal: the simulated arm pressed against its stand there and stopped short
    (dinner_lefthanded-test-00018, a glass moved out of the plate's way)."""
    from lvdiffusor.sim.arm import UR10_REST, IKError, Kinematics, aimed_seeds
    from lvdiffusor.sim.world import arm_base, pedestal_box

    base = arm_base(dinner, cfg)
    args = (base, cfg.suction.tip_length, cfg.suction.tip_radius, cfg.arm.scale, cfg.ik.refinements, cfg.ik.tolerance)
    bare, guarded = Kinematics(*args), Kinematics(*args, pedestal=pedestal_box(base))
    try:
        near = [0.069, -0.261, cfg.table_height + 0.12 + cfg.suction.approach_clearance]
        solved = []
        for seed in aimed_seeds(base, near):
            try:
                solved.append(bare.solve(near, seed))
            except IKError:
                pass
        assert solved and all(guarded.hits_pedestal(q) for q in solved)
        for seed in aimed_seeds(base, near):
            with pytest.raises(IKError):
                guarded.solve(near, seed)
        assert not guarded.hits_pedestal(UR10_REST)
        far = [0.0, 0.15, cfg.table_height + 0.15]  # the middle of the table: solved as before
        seed = aimed_seeds(base, far)[0]
        assert np.allclose(guarded.solve(far, seed), bare.solve(far, seed))
    finally:
        bare.close()
        guarded.close()


def test_free_place_keeps_to_the_places_the_arm_can_set_down(dinner, cfg):
    scene = _scene(("plate", 0.26, 0.26, -0.25, 0.0), ("glass", 0.08, 0.08, 0.2, 0.0))
    world = build_world(dinner, scene, cfg)
    try:
        step, margin = cfg.planner.free_place_step, cfg.planner.free_place_margin
        nearest = free_place(world, 1, [], step, margin)
        asked = []
        place = free_place(world, 1, [], step, margin, lambda xy: asked.append(xy) or xy[1] > 0.15)
        assert place is not None and place[1] > 0.15 and nearest[1] <= 0.15
        assert len(asked) > 1 and all(a[1] <= 0.15 for a in asked[:-1])  # asked in order, until one held
        assert free_place(world, 1, [], step, margin, lambda xy: False) is None
    finally:
        world.close()


def _turned(*objs) -> Scene:
    return Scene("t", [SceneObject(c, w, h, x, y, yaw=t) for c, w, h, x, y, t in objs])


def test_objects_are_turned_to_their_goal_yaw_in_transit(dinner, cfg):
    """Issue 31: the tool turns each held object about z on the way; a knife (half-turn symmetric)
    and a cup (no symmetry: its handle) land within 2 cm and 10 degrees of their goal poses, the
    cup turned almost a half turn."""
    scene = _turned(("knife", 0.02, 0.21, 0.3, -0.1, 0.9), ("cup", 0.11, 0.08, -0.3, 0.1, 0.1))
    goal = [[-0.15, 0.1, -0.5], [0.2, 0.05, 3.0]]
    r = run_episode(dinner, scene, goal, cfg)
    knife, cup = r.objects
    assert knife.success and cup.success, [(o.reason, o.yaw_error_deg) for o in r.objects]
    for o, g in zip(r.objects, goal):
        assert o.yaw_error_deg <= cfg.success_yaw_tolerance_deg / 2
        assert o.goal_yaw == g[2]
    # The cup has no symmetry to spare it: it turned 2.9 rad, and its final yaw is 3.0's.
    assert abs(((cup.final_yaw - 3.0) + np.pi) % (2 * np.pi) - np.pi) < np.radians(5)
    assert r.to_dict()["objects"][1]["yaw_error_deg"] == cup.yaw_error_deg


def test_symmetry_spares_a_turn_and_round_objects_are_never_turned(dinner, cfg, monkeypatch):
    """A knife asked for its yaw plus a half turn is the same knife: it is carried without a
    turn; a plate's goal yaw is not one it can miss."""
    from lvdiffusor.sim.planner import Rearranger

    turns = []
    real = Rearranger.tip_turns

    def recording(self, k, yaw):
        out = real(self, k, yaw)
        turns.append((self.world.objects[k].category, out[0] - self.ctrl.tip_yaw))
        return out

    monkeypatch.setattr(Rearranger, "tip_turns", recording)
    scene = _turned(("knife", 0.02, 0.21, 0.3, -0.1, 0.4), ("plate", 0.26, 0.26, -0.25, 0.05, 0.0))
    r = run_episode(dinner, scene, [[-0.1, -0.15, 0.4 + np.pi], [0.15, 0.1, 2.0]], cfg)
    assert all(o.success for o in r.objects), [o.reason for o in r.objects]
    assert dict(turns)["plate"] == 0.0
    assert abs(dict(turns)["knife"]) < np.radians(2)
    assert r.objects[1].yaw_error_deg == 0.0 and r.objects[1].symmetry == "full"


def test_turns_keep_the_wrist_within_its_joint_limits(dinner, cfg, monkeypatch):
    """Four forks each turned by most of a half turn the same way: the empty tool unwinds before
    every pick, so the joints stay inside the UR10's limits all episode long."""
    from lvdiffusor.sim.arm import UR10_LOWER, UR10_UPPER
    from lvdiffusor.sim import world as world_module

    seen = []
    real = world_module.World.step

    def step(self, n=1):
        real(self, n)
        states = p.getJointStates(self.arm.body, self.arm.joints, physicsClientId=self.client)
        seen.append([s[0] for s in states])

    scene = _turned(*[("fork", 0.03, 0.18, -0.3 + 0.15 * k, -0.15, 0.0) for k in range(4)])
    goal = [[-0.3 + 0.15 * k, 0.12, np.radians(85)] for k in range(4)]
    monkeypatch.setattr(world_module.World, "step", step)
    r = run_episode(dinner, scene, goal, cfg)
    assert all(o.success for o in r.objects), [(o.reason, o.yaw_error_deg) for o in r.objects]
    q = np.array(seen)
    assert np.all(q >= UR10_LOWER - 0.05) and np.all(q <= UR10_UPPER + 0.05)


def test_a_goal_reached_at_the_wrong_yaw_fails_off_yaw(dinner, cfg, monkeypatch):
    """Success is within 2 cm and within 10 degrees: an arm that carried the knife without turning
    it sets it down on its centre, and the outcome says the yaw is what failed."""
    from lvdiffusor.sim.planner import Rearranger

    monkeypatch.setattr(Rearranger, "tip_turns", lambda self, k, yaw: [self.ctrl.tip_yaw])
    scene = _turned(("knife", 0.02, 0.21, 0.3, -0.1, 0.0))
    r = run_episode(dinner, scene, [[-0.2, 0.1, 0.8]], cfg)
    o = r.objects[0]
    assert o.error < cfg.success_tolerance and not o.success
    assert o.reason == "off_yaw" and o.yaw_error_deg == pytest.approx(np.degrees(0.8), abs=3)
    assert summarize_one(r)["median_yaw_error_deg"] == pytest.approx(o.yaw_error_deg)


def summarize_one(r):
    from lvdiffusor.sim import summarize

    return summarize([r])


def test_centres_keep_the_start_yaw_and_a_misshapen_goal_is_named(dinner, cfg):
    from lvdiffusor.sim.episode import check_goals

    scene = _turned(("knife", 0.02, 0.21, 0.3, -0.1, 0.7))
    np.testing.assert_array_equal(check_goals(dinner, scene, [[0.0, 0.1]]), [[0.0, 0.1, 0.7]])
    with pytest.raises(GoalError, match=r"scene t: goal has shape \(1, 4\), expected \(1, 3\) poses or \(1, 2\)"):
        check_goals(dinner, scene, [[0.0, 0.1, 0.0, 1.0]])
    # A knife turned across near the edge leaves the workspace only as turned.
    edge = dinner.ws.width / 2 - 0.02
    check_goals(dinner, scene, [[edge, 0.0, 0.0]])
    with pytest.raises(GoalError, match="outside"):
        check_goals(dinner, scene, [[edge, 0.0, np.pi / 2]])


def test_a_blocker_with_no_room_to_go_is_waited_for(office, cfg, monkeypatch):
    """Algorithm 1 moves a blocker away; when the desk has no free place for it (a monitor lying
    askew in the middle of the clutter), the object it blocks is put off to the end, once: by then
    the monitor stands at its own goal, out of the way. Here free_place finds no room for the
    monitor; the book waits, and both reach their goals without anything moved away."""
    from lvdiffusor.sim import planner

    real = planner.free_place

    def no_room_for_the_monitor(world, j, *args, **kwargs):
        return None if world.objects[j].category == "monitor" else real(world, j, *args, **kwargs)

    moved = []
    real_transport = planner.Rearranger._transport

    def transport(self, k, xy, failure_owner, yaw=None):
        moved.append(self.world.objects[k].category)
        return real_transport(self, k, xy, failure_owner, yaw)

    monkeypatch.setattr(planner, "free_place", no_room_for_the_monitor)
    monkeypatch.setattr(planner.Rearranger, "_transport", transport)
    scene = _turned(("book", 0.15, 0.22, -0.45, 0.2, 0.0), ("monitor", 0.5, 0.2, 0.0, 0.0, 0.5))
    r = run_episode(office, scene, [[0.05, 0.05, 0.0], [0.0, -0.22, 0.0]], cfg)
    assert moved == ["monitor", "book"]
    assert all(o.success for o in r.objects), [o.reason for o in r.objects]
    assert [o.moved_away for o in r.objects] == [0, 0]


def test_a_blocker_is_moved_away_turned_to_its_goal_yaw(office, cfg, monkeypatch):
    """A keyboard lying at 45 degrees covers the book's goal: it is set down out of the way turned
    to its own goal yaw (the least room it can take), and later placed without another turn."""
    from lvdiffusor.sim import planner

    asked = []
    real = planner.free_place

    def spy(world, j, avoid, step, margin, reachable=None, yaw=None):
        asked.append((world.objects[j].category, yaw))
        return real(world, j, avoid, step, margin, reachable, yaw)

    monkeypatch.setattr(planner, "free_place", spy)
    scene = _turned(("book", 0.15, 0.22, -0.45, 0.2, 0.0), ("keyboard", 0.42, 0.15, 0.05, 0.0, np.pi / 4))
    r = run_episode(office, scene, [[0.05, 0.0, 0.0], [0.0, -0.25, 0.05]], cfg)
    assert asked and asked[0] == ("keyboard", 0.05)
    assert r.objects[1].moved_away == 1
    assert all(o.success for o in r.objects), [o.reason for o in r.objects]
