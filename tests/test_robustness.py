"""The robustness sweep (issues 7 and 11): each case gets one clear message, and nothing
already written is lost. Each runs the real stage scripts in a temporary copy of the project;
the full disk is a real full filesystem where the test may mount one (see faults.py)."""

from __future__ import annotations

import hashlib
import json
import signal
import socket
import struct
import subprocess
import sys
import time
import zlib

import pytest
from faults import FULL, full_disk, read_only
from pipeline_repo import env_for, make_repo, run

DOMAIN = "office_vanilla"
# Stages run untracked (MLflow's import and store cost seconds per process) except in the tests
# of tracking itself, which switch it on.
UNTRACKED = {"LVD_TRACKING": "0"}
TRACKED = {"LVD_TRACKING": "1"}


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    repo = make_repo(tmp_path_factory.mktemp("robust"))
    for stage in ("prompts", "imagine", "detect"):
        run(["python", f"stages/{stage}.py", "--domain", DOMAIN], repo, timeout=300, env=UNTRACKED)
    return repo


@pytest.fixture(scope="module")
def dataset_repo(repo):
    """The module's repository with the datasets made too (for `train`)."""
    for name in ("refine", "imagine_text_only", "dataset"):
        stage(repo, name, check=True)
    return repo


def stage(repo, name, *args, check=False, preexec_fn=None, env=None):
    """Runs a stage script (untracked unless `env` says otherwise) and returns the process."""
    proc = subprocess.run(["python", f"stages/{name}.py", "--domain", DOMAIN, *args], cwd=repo, capture_output=True,
                          text=True, timeout=300, env=env_for(repo) | UNTRACKED | (env or {}), preexec_fn=preexec_fn)
    assert not check or proc.returncode == 0, proc.stderr
    return proc


def tree_digest(folder):
    """Returns a digest of every file's name and bytes under `folder`."""
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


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
        metrics = json.loads((repo / "reports" / "domains" / DOMAIN / "detect.json").read_text())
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
        assert json.loads((repo / "reports" / "domains" / DOMAIN / "detect.json").read_text())["scenes_without_detections"] >= 1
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
    proc = run([sys.executable, "-c", script], repo, check=False, env=UNTRACKED)
    line = one_line(proc, "prompts: error: No space left on device")
    assert "prompts.parquet" in line
    assert sha(out) == before
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".prompts.parquet")], "no temp file left"


def test_llm_server_down_is_one_line(repo):
    refined = repo / "data" / DOMAIN / "refined.parquet"
    before = sha(refined) if refined.exists() else None
    proc = run(["python", "stages/refine.py", "--domain", DOMAIN, "llm=openai",
                "llm.base_url=http://127.0.0.1:9/v1", "llm.timeout=2", "llm.max_retries=0", "profile=smoke"],
               repo, check=False, env=UNTRACKED)
    line = one_line(proc, "refine: error:")
    assert "127.0.0.1:9" in line
    # what an earlier refine wrote (or its absence) is as it was, and no half-written file is left
    assert (sha(refined) if refined.exists() else None) == before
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


# --- issue 11 ---------------------------------------------------------------------------------


def test_imagine_on_a_full_disk_fails_and_keeps_the_images(repo, tmp_path):
    """45 images once became 0 with exit 0: now any failed write fails the stage, naming the file."""
    data = repo / "data" / DOMAIN
    with full_disk(data, free=600_000, scratch=tmp_path) as (how, limit):
        before = tree_digest(data / "images"), sha(data / "vlm_truth.parquet")
        proc = stage(repo, "imagine", preexec_fn=limit, env=UNTRACKED)
        line = one_line(proc, "imagine: error:")
        assert any(f"imagine: error: {reason}: {data / 'images'}/" in line for reason in FULL), (how, line)
        assert line.endswith(".png")
        assert (tree_digest(data / "images"), sha(data / "vlm_truth.parquet")) == before  # no swap happened
        assert [p.name for p in data.iterdir() if p.name.startswith(".")] == []  # no temp folder left


def test_train_on_a_full_disk_is_one_line_and_keeps_the_model(dataset_repo, tmp_path):
    models = dataset_repo / "models" / DOMAIN / "full"
    models.mkdir(parents=True, exist_ok=True)
    (models / "seed0.pt").write_bytes(b"the previous model")
    with full_disk(models, free=100_000, scratch=tmp_path) as (how, limit):
        proc = stage(dataset_repo, "train", "--variant", "full", "--seed", "0", preexec_fn=limit,
                     env=UNTRACKED)
        line = one_line(proc, "train: error:")
        assert line in [f"train: error: {reason}: {models / 'seed0.pt'}" for reason in FULL], (how, line)
        assert (models / "seed0.pt").read_bytes() == b"the previous model"
        assert sorted(p.name for p in models.iterdir()) == ["seed0.pt"]  # the temp file is gone


def test_a_folder_that_cannot_be_written_is_named_not_the_temp_file(repo):
    data = repo / "data" / DOMAIN
    before = sha(data / "prompts.parquet")
    with read_only(data) as how:
        line = one_line(stage(repo, "prompts"), "prompts: error:")
    # "Read-only file system" on the bind mount, "Permission denied" under the mode
    assert line.endswith(f": {data / 'prompts.parquet'}") and ".prompts.parquet." not in line, (how, line)
    assert sha(data / "prompts.parquet") == before


def test_a_read_only_tracking_store_is_one_line_without_sql(repo):
    store = repo / "mlflow.db"
    stage(repo, "prompts", check=True, env=TRACKED)  # makes the store
    assert store.exists()
    prompts = repo / "data" / DOMAIN / "prompts.parquet"
    before = sha(prompts)
    with read_only(store):
        line = one_line(stage(repo, "prompts", env=TRACKED), "prompts: error:")
    assert line == f"prompts: error: the MLflow store {store} cannot be used: attempt to write a readonly database"
    assert sha(prompts) == before


def bomb_png(path, width, height):
    """Writes a valid PNG header claiming width x height pixels over a tiny compressed body."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    body = zlib.compress(b"\x00" * (width + 1) * 16, 9)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", body) + chunk(b"IEND", b""))


def test_a_decompression_bomb_is_skipped_and_counted(repo):
    images = sorted((repo / "data" / DOMAIN / "images").glob("*.png"))
    victims = images[:2]
    originals = [v.read_bytes() for v in victims]
    bomb_png(victims[0], 20_000, 20_000)  # 400 Mpx: PIL's error bound
    bomb_png(victims[1], 10_000, 10_000)  # 100 Mpx: PIL's warning bound, refused too
    try:
        proc = stage(repo, "detect", check=True)
        for v in victims:
            assert f"skipped {v}: unreadable image:" in proc.stderr and "decompression bomb" in proc.stderr
        metrics = json.loads((repo / "reports" / "domains" / DOMAIN / "detect.json").read_text())
        assert metrics["unreadable_images"] == 2 and metrics["images"] == len(images) - 2
    finally:
        for v, data in zip(victims, originals):
            v.write_bytes(data)


def _runs_of(repo, stage_name):
    from lvdiffusor.jobs.tracking import store_client

    client = store_client(f"sqlite:///{repo / 'mlflow.db'}")  # takes turns with the stage at making the tables
    exp = client.get_experiment_by_name(f"lvdiffusor-{DOMAIN}")
    if exp is None:  # no stage of the domain has opened a run yet
        return client, []
    return client, client.search_runs([exp.experiment_id], f"tags.stage = '{stage_name}'")


def _start_hanging_refine(repo, port):
    """Starts refine against a server that accepts and never answers; returns it once its run is RUNNING."""
    cmd = ["python", "stages/refine.py", "--domain", DOMAIN, "llm=openai", f"llm.base_url=http://127.0.0.1:{port}/v1",
           "llm.timeout=300", "llm.max_retries=0", "llm.cache=call", "profile=smoke"]
    proc = subprocess.Popen(cmd, cwd=repo, env=env_for(repo), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        client, runs = _runs_of(repo, "refine")
        mine = [r for r in runs if r.data.tags.get("lvd.pid") == str(proc.pid)]
        if mine and mine[0].info.status == "RUNNING":
            return proc, client, mine[0].info.run_id
        time.sleep(0.2)
    proc.kill()
    raise AssertionError(f"refine never got to its run: {proc.communicate()[1][-2000:]}")


def test_a_terminated_or_killed_stage_leaves_no_run_running(repo):
    with socket.socket() as hole:
        hole.bind(("127.0.0.1", 0))
        hole.listen(64)  # accepts, never answers: refine waits inside its tracked run
        port = hole.getsockname()[1]
        proc, client, run_id = _start_hanging_refine(repo, port)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130 and err.strip().splitlines()[-1] == "refine: interrupted", err
        assert "Traceback" not in err
        assert client.get_run(run_id).info.status == "FAILED"

        proc, client, run_id = _start_hanging_refine(repo, port)
        proc.kill()  # SIGKILL: nothing of the process runs any more
        proc.communicate(timeout=120)
        assert client.get_run(run_id).info.status == "RUNNING"
    # The next run of the same stage and domain finds it dead and marks it FAILED.
    one_line(run(["python", "stages/refine.py", "--domain", DOMAIN, "llm=openai", "llm.base_url=http://127.0.0.1:9/v1",
                  "llm.timeout=2", "llm.max_retries=0", "profile=smoke"], repo, check=False), "refine: error:")
    assert client.get_run(run_id).info.status == "FAILED"
    _, runs = _runs_of(repo, "refine")
    assert not [r for r in runs if r.info.status == "RUNNING"]


def test_credentials_in_the_llm_url_are_refused_and_written_nowhere(repo, domains):
    """`http://user:token@host/v1` once reached mlflow.db, Hydra's log and stdout; credentials come
    from the environment only, so refine refuses such a URL in one line naming the variable."""
    secret = "tok-4f1e-never-written"
    started = time.time()
    proc = run(["python", "stages/refine.py", "--domain", DOMAIN, "llm=openai", "llm.model=lvd-rules",
                f"llm.base_url=http://lvd:{secret}@127.0.0.1:9/v1", "llm.max_retries=0", "llm.cache=call",
                "profile=smoke"], repo, timeout=300, check=False)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if "error" in line]
    assert len(lines) == 1 and "OPENAI_API_KEY" in lines[0] and "llm.base_url" in lines[0], proc.stderr
    assert secret not in proc.stdout + proc.stderr
    logs = [p for p in (repo / "outputs").rglob("*.log") if p.stat().st_mtime >= started - 1]
    written = [repo / "mlflow.db", *logs, *(repo / "data" / DOMAIN).glob("transcripts*.jsonl"),
               *(repo / "llm_cache").rglob("*.json")]
    assert [p for p in written if p.exists() and secret.encode() in p.read_bytes()] == []
