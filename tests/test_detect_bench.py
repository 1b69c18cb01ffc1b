"""`lvd bench images` runs and prints its figures (tiny counts: a smoke test, not a timing)."""

from __future__ import annotations

import re

from lvdiffusor.cli import main


def test_bench_images_prints_rates(capsys):
    assert main(["bench", "images", "--count", "2", "--repeats", "1", "--domain", "dinner_vanilla"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("dinner_vanilla     360x240: images/s")
    rates = [float(x) for x in re.findall(r"\b(\d+\.\d)\b", out[0])]
    assert len(rates) == 6 and all(r > 0 for r in rates)
    assert "detector vs what was drawn: precision" in out[1]
    assert re.match(r"default data set: \d+ images imagined and detected", out[2])


def test_bench_images_draws_other_prompts_and_the_orientations_either_way(capsys):
    from lvdiffusor.bench.images import main

    outs = []
    for on in ("off", "on"):
        assert main(["--count", "4", "--repeats", "1", "--domain", "dinner_vanilla", "--prompts-seed", "777001",
                     "--orientations", on]) == 0
        outs.append(capsys.readouterr().out)
    assert all("detector vs what was drawn" in out for out in outs)
    assert outs[0].splitlines()[1] != outs[1].splitlines()[1]  # the turned photos read otherwise
