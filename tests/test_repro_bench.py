"""`lvd bench repro`: how it reads the timestamped output of the quick start, and its refusals.
(The run itself takes half an hour, so it is a benchmark, not a test.)"""

from __future__ import annotations

import pytest

from lvdiffusor.errors import LvdError
from lvdiffusor.repro_bench import main, stage_seconds


def test_stages_run_from_their_line_to_the_next_and_a_foreach_is_summed():
    lines = [(0.0, "Collecting torch"), (110.0, "setup done: torch 2.13.0+cpu lvdiffusor 0.1.0"),
             (112.0, "Running stage 'prompts@a':"), (120.0, "> python stages/prompts.py --domain a"),
             (130.0, "Running stage 'prompts@b':"), (150.0, "Running stage 'report':"),
             (155.0, "Updating lock file 'dvc.lock'")]
    setup, stages = stage_seconds(lines, end=170.0)
    assert setup == 110.0
    assert stages == {"prompts": pytest.approx(38.0), "report": pytest.approx(20.0)}


def test_no_setup_line_and_no_stage_give_none_and_nothing():
    assert stage_seconds([(1.0, "Data and pipelines are up to date.")], end=2.0) == (None, {})


def test_an_existing_workdir_or_a_source_without_the_quick_start_is_refused(tmp_path):
    with pytest.raises(LvdError, match="--workdir"):
        main(["--workdir", str(tmp_path)])
    with pytest.raises(LvdError, match="quickstart.sh"):
        main(["--source", str(tmp_path), "--workdir", str(tmp_path / "new")])
