"""`lvd bench repro`: how it reads the timestamped output of the quick start, and its refusals.
(The run itself takes half an hour, so it is a benchmark, not a test.)"""

from __future__ import annotations

import pytest

from lvdiffusor.bench.repro import main, stage_seconds
from lvdiffusor.errors import LvdError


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


def test_a_skipped_or_cached_stage_ends_the_one_before_it():
    lines = [(10.0, "setup done: x"), (11.0, "Running stage 'train@a':"),
             (50.0, "Stage 'execute@a' didn't change, skipping"),
             (52.0, "Stage 'evaluate@a' is cached - skipping run, checking out outputs"), (60.0, "Running stage 'report':")]
    assert stage_seconds(lines, end=61.0)[1] == {"train": pytest.approx(39.0), "execute": pytest.approx(2.0),
                                                 "evaluate": pytest.approx(8.0), "report": pytest.approx(1.0)}


def _source(tmp_path, script: str):
    """A git repository whose scripts/quickstart.sh is `script`: the bench's stand-in for the project."""
    import subprocess

    src = tmp_path / "src"
    (src / "scripts").mkdir(parents=True)
    (src / "scripts" / "quickstart.sh").write_text(script)
    git = ["git", "-C", str(src), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run(["git", "init", "-q", str(src)], check=True)
    subprocess.run([*git, "add", "."], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "quick start"], check=True)
    return src


def test_a_run_prints_the_set_up_each_stage_and_the_whole_and_removes_the_clone(tmp_path, capsys):
    src = _source(tmp_path, 'echo "$@" > args.txt\necho "setup done: fake"\necho "Running stage \'prompts@a\':"\n'
                            'echo "Running stage \'report\':"\n')
    work, log = tmp_path / "clone", tmp_path / "log.txt"
    assert main(["--source", str(src), "--workdir", str(work), "--log", str(log), "--keep", "--no-probe"]) == 0
    out = capsys.readouterr().out
    assert "bash scripts/quickstart.sh --force" in out and (work / "args.txt").read_text().strip() == "--force"
    assert "  prompts " in out and "  report " in out
    assert "set-up " in out and "dvc repro " in out and "whole quick start " in out
    assert "Running stage 'report':" in log.read_text()
    gone = tmp_path / "gone"
    assert main(["--source", str(src), "--workdir", str(gone), "--no-force", "--no-probe"]) == 0
    assert not gone.exists() and "quickstart.sh --force" not in capsys.readouterr().out


def test_a_failed_quick_start_or_one_without_its_set_up_line_keeps_the_clone_and_says_where(tmp_path):
    src = _source(tmp_path, 'echo "setup done: fake"\necho "ERROR: a stage broke"\nexit 3\n')
    with pytest.raises(LvdError, match=r"exit 3\).*kept in .*clone1(.|\n)*a stage broke"):
        main(["--source", str(src), "--workdir", str(tmp_path / "clone1"), "--no-probe"])
    assert (tmp_path / "clone1" / "scripts" / "quickstart.sh").is_file()
    quiet = _source(tmp_path / "q", 'echo "Running stage \'report\':"\n')
    with pytest.raises(LvdError, match="no 'setup done:' line"):
        main(["--source", str(quiet), "--workdir", str(tmp_path / "clone2"), "--no-probe"])
    assert (tmp_path / "clone2").is_dir()


def test_a_source_git_cannot_clone_is_named(tmp_path):
    (tmp_path / "plain" / "scripts").mkdir(parents=True)
    (tmp_path / "plain" / "scripts" / "quickstart.sh").write_text("echo hi\n")
    with pytest.raises(LvdError, match="--source .*plain: git clone failed"):
        main(["--source", str(tmp_path / "plain"), "--workdir", str(tmp_path / "clone")])


def test_a_bench_stopped_by_sigterm_stops_the_quick_start_and_what_it_started(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    # a quick start whose "stage" outlives bash: a background sleep that writes its pid
    src = _source(tmp_path, 'echo "setup done: fake"\necho "Running stage \'train@a\':"\n'
                            '(sleep 300 & echo $! > "$PIDFILE"; wait) &\nsleep 300\n')
    pidfile = tmp_path / "stage.pid"
    bench = subprocess.Popen([sys.executable, "-c", "import sys; from lvdiffusor.bench.repro import main; "
                              "sys.exit(main(sys.argv[1:]))", "--source", str(src), "--workdir", str(tmp_path / "c"),
                              "--no-probe"],
                             env={**os.environ, "PIDFILE": str(pidfile)}, stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (pidfile.is_file() and pidfile.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.1)
    stage = int(pidfile.read_text())
    os.kill(stage, 0)  # running
    bench.send_signal(signal.SIGTERM)
    out, _ = bench.communicate(timeout=120)
    assert bench.returncode == 128 + signal.SIGTERM and "Running stage 'train@a'" in out
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            os.kill(stage, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"the stage's process {stage} outlived the bench")
    assert not (tmp_path / "c").exists()  # stopped, not failed: the clone is removed


def test_the_probe_runs_before_and_after_the_quick_start_and_its_figures_are_printed(tmp_path, capsys, monkeypatch):
    import lvdiffusor.bench.probe as probe_module

    calls = []

    def fake_probe(repeats: int = 3):
        calls.append((tmp_path / "clone" / "started.txt").exists())
        return probe_module.Probe("Test CPU", 1.25 + len(calls), 0.5, repeats)

    monkeypatch.setattr(probe_module, "probe", fake_probe)
    src = _source(tmp_path, 'touch started.txt\necho "setup done: fake"\necho "Running stage \'report\':"\n')
    assert main(["--source", str(src), "--workdir", str(tmp_path / "clone"), "--keep"]) == 0
    out = capsys.readouterr().out
    assert calls == [False, True]  # once before the quick start began, once after it ended
    assert "probe (Test CPU, one thread, median of 3): 2.75 s = training 2.25 s + images 0.50 s" in out
    assert "after it 3.75 s" in out and "load average" in out


def test_the_probe_is_the_same_work_each_time_and_times_both_parts(monkeypatch):
    import lvdiffusor.bench.probe as probe_module

    monkeypatch.setattr(probe_module, "TRAIN_STEPS", 3)
    monkeypatch.setattr(probe_module, "IMAGES", 2)
    train, images = probe_module._training(), probe_module._images()
    assert train() == train()  # seeded: the same network, data and steps each call
    assert images() == images() > 0  # the same images, and blobs found in them
    result = probe_module.probe(repeats=1)
    assert result.train_s > 0 and result.images_s > 0 and result.total_s == result.train_s + result.images_s
    with pytest.raises(ValueError, match="repeats"):
        probe_module.probe(repeats=0)
