"""The robustness sweep (issue 7): each case gets one clear message, and nothing already
written is lost. Each runs the real stage scripts in a temporary copy of the project."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys

import pytest

from pipeline_repo import make_repo, run

DOMAIN = "office_vanilla"


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    repo = make_repo(tmp_path_factory.mktemp("robust"))
    for stage in ("prompts", "imagine", "detect"):
        run(["python", f"stages/{stage}.py", "--domain", DOMAIN], repo, timeout=300)
    return repo


def stage(repo, name, *args, check=False):
    return run(["python", f"stages/{name}.py", "--domain", DOMAIN, *args], repo, timeout=300, check=check)


def sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def one_line(proc, prefix):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    errors = [k for k, line in enumerate(lines) if line.startswith(prefix)]
    assert errors == [len(lines) - 1], proc.stderr  # one error line, and it is the last
    return lines[-1]


def test_corrupt_png_is_named_skipped_and_counted(repo):
    images = sorted((repo / "data" / DOMAIN / "images").glob("*.png"))
    victim = images[0]
    original = victim.read_bytes()
    victim.write_bytes(original[: len(original) // 3])
    try:
        proc = stage(repo, "detect", check=True)
        assert f"skipped {victim}" in proc.stderr or victim.name in proc.stderr
        metrics = json.loads((repo / "reports" / DOMAIN / "detect.json").read_text())
        assert metrics["unreadable_images"] == 1
        assert metrics["images"] == len(images) - 1
    finally:
        victim.write_bytes(original)


def test_image_with_no_detections_is_reported(repo):
    from PIL import Image

    images = sorted((repo / "data" / DOMAIN / "images").glob("*.png"))
    victim = images[1]
    original = victim.read_bytes()
    with Image.open(victim) as im:
        blank = Image.new("RGB", im.size, im.getpixel((1, 1)))
    blank.save(victim)
    try:
        proc = stage(repo, "detect", check=True)
        assert f"no objects detected in {victim.name}" in proc.stderr
        assert json.loads((repo / "reports" / DOMAIN / "detect.json").read_text())["scenes_without_detections"] >= 1
    finally:
        victim.write_bytes(original)


def test_wrong_schema_parquet_names_the_column(repo):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = repo / "data" / DOMAIN / "detections.parquet"
    original = path.read_bytes()
    table = pq.read_table(path)
    table = table.set_column(table.schema.get_field_index("x"), "x", table.column("x").cast(pa.float64()))
    pq.write_table(table, path)
    try:
        before = {p: sha(p) for p in (repo / "data" / DOMAIN).glob("refined.parquet")}
        line = one_line(stage(repo, "refine"), "refine: error:")
        assert "detections.parquet: column 'x' has type double, expected float" in line
        assert {p: sha(p) for p in before} == before
    finally:
        path.write_bytes(original)


def test_invalid_params_value_is_named(repo):
    params = repo / "params.yaml"
    original = params.read_text()
    try:
        from omegaconf import OmegaConf

        cfg = OmegaConf.load(params)
        cfg.domains.office_vanilla.sizes.train = -5
        params.write_text(OmegaConf.to_yaml(cfg))
        line = one_line(stage(repo, "prompts"), "prompts: error:")
        assert "domains.office_vanilla.sizes.train" in line
        params.write_text(original + "\n  - not: [valid\n")
        line = one_line(stage(repo, "prompts"), "prompts: error:")
        assert "params.yaml: not valid YAML" in line
    finally:
        params.write_text(original)


def test_full_disk_keeps_what_was_written(repo):
    """A write that fails with ENOSPC: one line, and the previous output is untouched."""
    out = repo / "data" / DOMAIN / "prompts.parquet"
    before = sha(out)
    script = (
        "import errno, runpy, sys, pyarrow.parquet as pq\n"
        "def full(*a, **k): raise OSError(errno.ENOSPC, 'No space left on device', str(a[1]))\n"
        "pq.write_table = full\n"
        f"sys.argv = ['stages/prompts.py', '--domain', '{DOMAIN}']\n"
        "runpy.run_path('stages/prompts.py', run_name='__main__')\n"
    )
    proc = run([sys.executable, "-c", script], repo, check=False)
    line = one_line(proc, "prompts: error: No space left on device")
    assert "prompts.parquet" in line
    assert sha(out) == before
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".prompts.parquet")], "no temp file left"


def test_llm_server_down_is_one_line(repo):
    proc = run(["python", "stages/refine.py", "--domain", DOMAIN, "llm=openai",
                "llm.base_url=http://127.0.0.1:9/v1", "llm.timeout=2", "llm.max_retries=0", "profile=smoke"],
               repo, check=False)
    line = one_line(proc, "refine: error:")
    assert "127.0.0.1:9" in line
    # the fixture never ran refine: nothing, not even a half-written file, may be there now
    assert not (repo / "data" / DOMAIN / "refined.parquet").exists()
    assert not list((repo / "data" / DOMAIN).glob(".refined.parquet*"))


def test_truncated_model_file_is_one_line(repo, tmp_path):
    model = tmp_path / "full.pt"
    model.write_bytes(b"PK\x03\x04 truncated")
    scenes = tmp_path / "scenes.json"
    scenes.write_text(json.dumps({"scenes": [{"id": "s1", "objects": [
        {"category": "keyboard", "width": 0.42, "height": 0.14}, {"category": "mouse", "width": 0.06, "height": 0.1}]}]}))
    proc = run(["lvd", "sample", "--domain", DOMAIN, "--input", str(scenes), "--output", str(tmp_path / "o.json"),
                "--model", str(model)], repo, check=False)
    line = one_line(proc, "lvd sample: error:")
    assert str(model) in line
    assert not (tmp_path / "o.json").exists()
