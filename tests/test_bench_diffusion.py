"""`lvd bench diffusion` on a small untrained model: its solver table, and what each solver samples with."""

from __future__ import annotations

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
