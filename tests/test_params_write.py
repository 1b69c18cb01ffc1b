"""`lvd params --write` validates every block as the stages do, before it writes, and never
writes credentials or the environment into params.yaml (issue 28)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from lvdiffusor.cli import main as lvd_main

SECRET = "pw-9c1d-never-written"


@pytest.fixture()
def repo(tmp_path, root, monkeypatch):
    """A copy of conf/ and params.yaml that `lvd params` composes and writes (LVD_ROOT)."""
    shutil.copytree(root / "conf", tmp_path / "conf")
    shutil.copy2(root / "params.yaml", tmp_path / "params.yaml")
    shutil.copy2(root / "dvc.yaml", tmp_path / "dvc.yaml")
    monkeypatch.setenv("LVD_ROOT", str(tmp_path))
    return tmp_path


def lvd(capsys, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        rc = lvd_main(list(argv))
    except SystemExit as err:  # argparse
        rc = err.code
    out, err = capsys.readouterr()
    return rc, out, err


def refused(repo, capsys, *overrides: str) -> str:
    """Runs `lvd params --write` and returns its one error line, after checking that it exits 2
    and leaves params.yaml byte for byte as it was."""
    before = (repo / "params.yaml").read_bytes()
    rc, out, err = lvd(capsys, "params", "--write", *overrides)
    assert rc == 2, (overrides, rc, out, err)
    assert (repo / "params.yaml").read_bytes() == before, overrides
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("lvd params: error: "), err
    return lines[0]


@pytest.mark.parametrize("overrides, key", [
    (["train.lr=abc"], "params.yaml train.lr"),
    (["seeds=[]"], "params.yaml seeds"),
    (["train.steps=0"], "params.yaml train.steps"),
    (["sampler.temperature=nan"], "params.yaml sampler.temperature"),
    (["~train"], "params.yaml train"),
    (["train.workers=-5"], "params.yaml train.workers"),
    (["~seeds"], "params.yaml seeds"),
    (["seeds=null"], "params.yaml seeds"),
    (["domain_names=null"], "params.yaml domain_names"),
    (["~sampler.guidance"], "params.yaml sampler.guidance"),
    (["~llm"], "params.yaml llm"),
    (["+train.extra=1"], "params.yaml train.extra"),
    (["sampler.guidance.weight=inf"], "params.yaml sampler.guidance.weight"),
    (["sim.time_step=-1"], "params.yaml sim.time_step"),
    (["eval.kl.grid_size=2"], "params.yaml eval.kl.grid_size"),
    (["detector.min_confidence=7"], "params.yaml detector.min_confidence"),
    (["vlm.name=nope"], "params.yaml vlm.name"),
    (["model.hidden=abc"], "params.yaml model.hidden"),
    (["domains.dinner_vanilla.sizes.train=0"], "params.yaml domains.dinner_vanilla.sizes.train"),
    (["domain_names=[nowhere]"], "params.yaml domain_names"),
    (["llm=openai", "llm.timeout=0"], "params.yaml llm.timeout"),
    (["variants=[full,full]"], "params.yaml"),
])
def test_an_invalid_value_is_refused_before_writing(repo, capsys, overrides, key):
    line = refused(repo, capsys, *overrides)
    assert key in line, line


def test_an_unset_env_interpolation_is_refused_naming_the_key(repo, capsys, monkeypatch):
    monkeypatch.delenv("LVD_UNSET_VAR_28", raising=False)
    line = refused(repo, capsys, "llm=openai", "llm.base_url=${oc.env:LVD_UNSET_VAR_28}")
    assert "llm.base_url" in line, line


@pytest.mark.parametrize("override", [
    "llm.base_url=${oc.env:LVD_SECRET_VAR_28}",
    "llm.model=${oc.env:LVD_SECRET_VAR_28}",
    "llm.name=${oc.env:LVD_SECRET_VAR_28}",
    "llm.model='m-${oc.env:LVD_SECRET_VAR_28}'",
    "train.lr=${oc.env:LVD_SECRET_VAR_28}",
])
def test_the_environment_is_never_resolved_into_params_or_an_error_line(repo, capsys, monkeypatch, override):
    monkeypatch.setenv("LVD_SECRET_VAR_28", SECRET)
    line = refused(repo, capsys, "llm=openai", override)
    assert SECRET not in line and "llm." in line, line
    # Nor printed by `lvd params` (stdout is redirected into files).
    rc, out, err = lvd(capsys, "params", "llm=openai", override)
    assert rc == 2 and SECRET not in out + err, (rc, out, err)


@pytest.mark.parametrize("url", [
    f"http://user:{SECRET}@host/v1",
    f"https://{SECRET}@host:8443/v1",
    f"http://user:pa/{SECRET}@host/v1",      # "/" in the password: a traceback once
    f"http://user:pa#{SECRET}@host/v1",      # "#": Hydra's lexer refuses it
    f"http://user:pa?{SECRET}@host/v1",
    f"https://host/v1?api_key={SECRET}",
    f"https://host/v1?pass={SECRET}",
    f"https://host/v1#token={SECRET}",
])
def test_credentials_in_the_llm_url_are_never_written(repo, capsys, url):
    line = refused(repo, capsys, "llm=openai", f"llm.base_url='{url}'")  # quoted: Hydra passes it on
    assert SECRET not in line and "params.yaml llm.base_url" in line, line
    line = refused(repo, capsys, "llm=openai", f"llm.base_url={url}")  # Hydra may refuse it itself
    assert SECRET not in line, line


def test_the_refusal_names_the_environment_variable_to_use(repo, capsys):
    line = refused(repo, capsys, "llm=openai", f"llm.base_url=http://user:{SECRET}@host/v1")
    assert "params.yaml llm.base_url" in line and "OPENAI_API_KEY" in line and "llm.api_key_env" in line, line
    line = refused(repo, capsys, "llm=openai", "llm.api_key_env=MY_KEY", f"llm.base_url=http://u:{SECRET}@h/v1")
    assert "MY_KEY" in line, line


def test_a_key_given_as_the_variable_name_is_refused(repo, capsys):
    line = refused(repo, capsys, "llm=openai", f"llm.api_key_env=sk-proj-{SECRET}")
    assert "params.yaml llm.api_key_env" in line and SECRET not in line, line


def test_valid_overrides_are_written(repo, capsys):
    before = (repo / "params.yaml").read_bytes()
    rc, out, err = lvd(capsys, "params", "--write")
    assert rc == 0 and err == "", err
    assert (repo / "params.yaml").read_bytes() == before  # params.yaml is current: the same bytes
    rc, out, err = lvd(capsys, "params", "--write", "llm=openai", "llm.base_url='http://127.0.0.1:8765/v1?api-version=2024'",
                       "train.steps=7")
    assert rc == 0, err
    text = (repo / "params.yaml").read_text()
    assert "base_url: http://127.0.0.1:8765/v1?api-version=2024" in text and "steps: 7" in text


def test_the_lvd_process_prints_one_line_and_exits_2(repo):
    """The real `lvd` process: nothing else on stderr (pybullet prints a line at import)."""
    lvd = os.path.join(os.path.dirname(sys.executable), "lvd")
    before = (repo / "params.yaml").read_bytes()
    proc = subprocess.run([lvd, "params", "--write", "train.workers=-5"], cwd=repo, capture_output=True, text=True,
                          timeout=300, env=os.environ | {"LVD_ROOT": str(repo)})
    assert proc.returncode == 2 and proc.stderr.splitlines() == [
        "lvd params: error: params.yaml train.workers: Input should be greater than or equal to 0"], proc.stderr
    assert (repo / "params.yaml").read_bytes() == before
