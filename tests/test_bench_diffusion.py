"""`lvd bench diffusion` on a small untrained model: its solver table, and what each solver samples with."""

from __future__ import annotations

import re

import pytest

from lvdiffusor.bench import diffusion as bench
from lvdiffusor.errors import LvdError


def test_every_solver_samples_at_the_shared_temperature_and_threads(small_model_path, params, monkeypatch, capsys):
    """The configured solver takes params.yaml's sampler; another its own defaults plus what every
    solver shares (threads, temperature), so that the coverage column compares solvers only."""
    calls = []
    real = bench.draw_goals

    def spy(model, scenes, k, solver, options, seed):
        calls.append((solver, dict(options)))
        return real(model, scenes, k, solver, options, seed)

    monkeypatch.setattr(bench, "draw_goals", spy)
    rc = bench.main(["--model", str(small_model_path), "--scenes", "1,6", "--val", "3", "--k", "2", "--repeats", "1",
                     "--solvers", f"{params.sampler.name},dpm2:3"])
    assert rc in (0, None)
    out = capsys.readouterr().out
    # a table per batch size, in one run, each with every solver guided and not
    blocks = out.split("solvers (")[1:]
    assert [b.split()[0] for b in blocks] == ["1", "6"], out
    assert all(sum(line.split()[1:2] == ["guided"] for line in b.splitlines()) == 2 for b in blocks), out
    for solver in (params.sampler.name, "dpm2:3"):  # a row per solver spec, guided and not
        assert any(line.split()[:2] == [solver, "guided"] for line in out.splitlines()), out
        assert any(line.split()[:2] == [solver, "unguided"] for line in out.splitlines()), out
    temperature = params.sampler.temperature
    assert temperature != 1.0
    for solver, options in calls:
        assert options["temperature"] == temperature and options["num_threads"] == params.sampler.num_threads, solver
    assert {s for s, _ in calls} == {params.sampler.name, "dpm2"}
    with pytest.raises(LvdError, match="--scenes"):
        bench.main(["--model", str(small_model_path), "--scenes", "1,x"])
    assert all(o.get("steps") == 3 for s, o in calls if s == "dpm2")


def test_the_guidance_profile_times_the_network_the_guidance_and_both(small_model_path, capsys):
    rc = bench.main(["--model", str(small_model_path), "--guidance-profile", "--scenes", "1,3", "--repeats", "1"])
    assert rc == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if "calls: network alone" in line]
    assert [line.split()[0] for line in lines] == ["1", "3"]
    for line in lines:  # the guided calls of one solve: every network evaluation of heun's 12 steps
        assert re.search(r"scenes, \d+ calls: network alone [\d.]+ ms, guidance alone [\d.]+ ms \([\d.]+x the network\), "
                         r"interleaved [\d.]+ ms: [\d.]+x the two alone$", line), line
    with pytest.raises(LvdError, match="--guidance-profile needs --model"):
        bench.main(["--guidance-profile"])


def test_the_guidance_studys_one_goal_cost_is_guided_time_over_unguided(small_model_path, params, dinner, monkeypatch):
    """one_goal_cost solves each scene alone, guided and unguided in turn, and divides the medians:
    a setting that does nothing costs about 1x, one that projects costs more."""
    from lvdiffusor.config import to_dict
    from lvdiffusor.diffusion.model import load_model

    monkeypatch.setattr(bench, "ONE_GOAL_SCENES", 2)
    monkeypatch.setattr(bench, "ONE_GOAL_ROUNDS", 3)
    calls = []
    real = bench.draw_goals

    def spy(model, scenes, k, solver, options, seed):
        calls.append((len(scenes), "guidance" in options))
        return real(model, scenes, k, solver, options, seed)

    monkeypatch.setattr(bench, "draw_goals", spy)
    sampler = to_dict(params.sampler)
    name, guidance = sampler.pop("name"), sampler.pop("guidance")
    cost = bench.one_goal_cost(load_model(small_model_path), dinner, name, sampler, guidance, 0)
    assert cost > 0
    assert calls == [(1, False), (1, False), (1, True), (1, True)] * 3  # one goal at a time, in turn
