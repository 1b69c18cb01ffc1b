"""The hostile-user probe of issue 28, on data files: a FIFO (or any non-regular file) among the
images, null keys and repeated rows in a dataset file, parquet files with corrupt data pages,
a malformed dataset.json, and a stage override that the composed config lacks. Each is one line
naming the file (and the column, or the key), never a hang or a traceback."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image

from lvdiffusor.cli import main
from lvdiffusor.data import DETECTIONS_SCHEMA, LAYOUT_SCHEMA, PROMPTS_SCHEMA, SchemaError, read_table, write_table
from lvdiffusor.dataset_variants import DATASET_SCHEMA

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = "dinner_vanilla"
BOUND_S = 60  # what a hang is: none of these cases takes more than a few seconds when it is mended


def call_bounded(fn, *args, timeout: float = BOUND_S, unblock=None):
    """Returns fn(*args) run in a thread, or fails the test when it has not returned in `timeout`
    seconds (then `unblock()` is called so that the thread can end). An exception of fn is raised."""
    out: dict = {}

    def target():
        try:
            out["value"] = fn(*args)
        except BaseException as err:  # handed to the test thread
            out["error"] = err

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        if unblock:
            unblock()
        thread.join(10)
        pytest.fail(f"{getattr(fn, '__name__', fn)} did not return in {timeout} s (it hangs)")
    if "error" in out:
        raise out["error"]
    return out.get("value")


def open_fifo_writer(path: Path) -> None:
    """Opens and closes the write end of the FIFO at `path`: a reader blocked opening it goes on (EOF)."""
    try:
        os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
    except OSError:
        pass


def one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in text, text
    return lines[0]


# ----------------------------------------------------------------------------- 1. non-regular images


def _png(path: Path) -> None:
    Image.new("RGB", (40, 30), (150, 100, 62)).save(path)


def test_a_fifo_device_socket_or_folder_named_png_is_an_unreadable_image(tmp_path):
    from lvdiffusor.detect.base import DetectorError
    from lvdiffusor.jobs.detect import load_image

    fifo = tmp_path / "fifo.png"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.png"
    folder.mkdir()
    device = tmp_path / "device.png"
    device.symlink_to("/dev/zero")
    sock_path = tmp_path / "sock.png"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(sock_path))
    try:
        for path, kind in ((fifo, "FIFO"), (folder, "directory"), (device, "character device"), (sock_path, "socket")):
            with pytest.raises(DetectorError) as info:
                call_bounded(load_image, path, unblock=lambda p=path: open_fifo_writer(p))
            assert str(info.value) == f"{path}: unreadable image: not a regular file (a {kind})", info.value
    finally:
        sock.close()
    good = tmp_path / "good.png"
    _png(good)
    assert load_image(good).size == (40, 30)


class _NoObjects:
    name = "none"

    def detect(self, image):
        return []


def test_detect_files_skips_and_counts_non_regular_images(tmp_path, capfd):
    from lvdiffusor.jobs.detect import detect_files

    images = tmp_path / "images"
    images.mkdir()
    _png(images / "s1.png")
    os.mkfifo(images / "s2.png")
    (images / "s3.png").mkdir()
    _png(images / "s4.png")
    files = sorted(images.glob("*.png"))
    run = call_bounded(detect_files, files, _NoObjects(), unblock=lambda: open_fifo_writer(images / "s2.png"))
    assert list(run.detections) == ["s1", "s4"]
    assert run.unreadable == ["s2.png", "s3.png"]
    err = capfd.readouterr().err
    assert f"detect: skipped {images / 's2.png'}: unreadable image: not a regular file (a FIFO)" in err
    assert f"detect: skipped {images / 's3.png'}: unreadable image: not a regular file (a directory)" in err


def test_detect_stage_with_a_fifo_among_the_images_ends_and_counts_it(tmp_path, params, dinner):
    from lvdiffusor.data import scenes_to_frame
    from lvdiffusor.prompting import make_prompts
    from lvdiffusor.scene import Scene
    from lvdiffusor.vlm import make_vlm

    prompts = make_prompts(dinner, 0).head(4)
    drawn = make_vlm(params.vlm, dinner).generate(prompts["prompt"].tolist(), prompts["seed"].tolist())
    data = tmp_path / "data" / DOMAIN
    (data / "images").mkdir(parents=True)
    write_table(prompts, data / "prompts.parquet", PROMPTS_SCHEMA)
    truth = [Scene(sid, g.truth) for sid, g in zip(prompts["scene_id"], drawn)]
    write_table(scenes_to_frame(truth, DOMAIN, dict(zip(prompts["scene_id"], prompts["split"]))), data / "vlm_truth.parquet",
                LAYOUT_SCHEMA)
    ids = list(prompts["scene_id"])
    for sid, g in zip(ids[:2], drawn[:2]):
        g.image.save(data / "images" / f"{sid}.png")
    fifo, folder = data / "images" / f"{ids[2]}.png", data / "images" / f"{ids[3]}.png"
    os.mkfifo(fifo)
    folder.mkdir()
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")
    env = {**os.environ, "LVD_ROOT": str(tmp_path), "LVD_TRACKING": "0"}
    try:
        res = subprocess.run([sys.executable, str(ROOT / "stages" / "detect.py"), "--domain", DOMAIN,
                              "--params", str(ROOT / "params.yaml")],
                             cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    except subprocess.TimeoutExpired:
        pytest.fail("detect hangs on a FIFO among the images")
    assert res.returncode == 0, res.stderr
    assert f"detect {DOMAIN}: skipped {fifo}: unreadable image: not a regular file (a FIFO)" in res.stderr
    assert f"detect {DOMAIN}: skipped {folder}: unreadable image: not a regular file (a directory)" in res.stderr
    assert res.stdout.strip().startswith(f"detect {DOMAIN}: 2 images (2 unreadable,")
    metrics = json.loads((tmp_path / "reports" / "domains" / DOMAIN / "detect.json").read_text())
    assert metrics["images"] == 2 and metrics["unreadable_images"] == 2


# ----------------------------------------------------------------------------- 2. null keys, repeated rows


def dataset_frame(scenes: int = 3) -> pd.DataFrame:
    rows = []
    for s in range(scenes):
        for i, (cat, x) in enumerate((("plate", 0.0), ("fork", -0.2), ("knife", 0.2))):
            rows.append({"scene_id": f"s{s}", "domain": DOMAIN, "split": "train", "object_index": i, "category": cat,
                         "width": 0.03, "height": 0.03, "x": x + 0.01 * s, "y": 0.0, "yaw": 0.0, "variant": "full",
                         "source": "refined", "prompt": f"prompt s{s}", "seed": s, "image_path": "",
                         "backends": "llm=rules", "removed": "", "moved": ""})
    return pd.DataFrame(rows, columns=list(DATASET_SCHEMA))


@pytest.mark.parametrize("column", ["category", "scene_id", "split", "domain", "variant", "object_index"])
def test_diff_of_a_null_key_names_the_file_and_column(tmp_path, capsys, column):
    good = tmp_path / "good.parquet"
    write_table(dataset_frame(), good, DATASET_SCHEMA)
    df = dataset_frame()
    df[column] = df[column].astype(object)
    df.loc[4, column] = None
    bad = tmp_path / "bad.parquet"
    write_table(df, bad, DATASET_SCHEMA)
    for args in ([str(good), str(bad)], [str(bad), str(good)]):
        assert main(["data", "diff", *args]) == 2
        line = one_line(capsys.readouterr().err)
        assert line.startswith(f"lvd data: error: {bad}: ") and f"column {column!r}" in line and "null" in line, line


def test_diff_of_repeated_rows_names_the_file_and_column(tmp_path, capsys):
    good = tmp_path / "good.parquet"
    write_table(dataset_frame(), good, DATASET_SCHEMA)
    df = dataset_frame()
    bad = tmp_path / "dup.parquet"
    write_table(pd.concat([df, df.iloc[[4]]], ignore_index=True), bad, DATASET_SCHEMA)
    assert main(["data", "diff", str(good), str(bad)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"lvd data: error: {bad}: scene s1: ") and "column 'object_index'" in line, line
    assert "appears 2 times" in line
    # One object index given twice with two categories is the same fault.
    df2 = dataset_frame()
    df2.loc[5, "object_index"] = 1
    write_table(df2, bad, DATASET_SCHEMA)
    assert main(["data", "diff", str(bad), str(good)]) == 2
    assert "column 'object_index'" in one_line(capsys.readouterr().err)
    # The same scene id in two domains of one file is no repetition.
    other = dataset_frame().assign(domain="office_vanilla")
    both = tmp_path / "both.parquet"
    write_table(pd.concat([dataset_frame(), other], ignore_index=True), both, DATASET_SCHEMA)
    assert main(["data", "diff", str(good), str(both)]) == 0
    assert "== office_vanilla / full  (only in B)" in capsys.readouterr().out


# ----------------------------------------------------------------------------- 3. corrupt data pages


def corrupt_parquet(path: Path, df: pd.DataFrame, schema: dict, column: str = "scene_id") -> None:
    """Writes `df` as a snappy parquet file with its schema intact and the middle of the data
    page of `column` flipped: the footer reads, the page does not decompress."""
    table = pa.Table.from_pandas(df, schema=pa.schema(list(schema.items())), preserve_index=False)
    pq.write_table(table, path, compression="snappy", use_dictionary=False)
    chunk = pq.ParquetFile(path).metadata.row_group(0).column(list(schema).index(column))
    data = bytearray(path.read_bytes())
    mid = chunk.data_page_offset + chunk.total_compressed_size // 2
    for k in range(mid - 4, mid + 4):
        data[k] ^= 0xFF
    path.write_bytes(bytes(data))
    assert pq.read_schema(path).names == list(schema)


def test_read_table_of_a_corrupt_data_page_names_the_file(tmp_path):
    path = tmp_path / "full.parquet"
    corrupt_parquet(path, dataset_frame(150), DATASET_SCHEMA)
    with pytest.raises(SchemaError) as info:
        read_table(path, DATASET_SCHEMA)
    assert str(info.value).startswith(f"{path}: unreadable parquet: ") and "\n" not in str(info.value), info.value


def test_diff_of_a_corrupt_parquet_names_the_file(tmp_path, capsys):
    good, bad = tmp_path / "good.parquet", tmp_path / "bad.parquet"
    write_table(dataset_frame(), good, DATASET_SCHEMA)
    corrupt_parquet(bad, dataset_frame(150), DATASET_SCHEMA, "x")
    assert main(["data", "diff", str(good), str(bad)]) == 2
    assert one_line(capsys.readouterr().err).startswith(f"lvd data: error: {bad}: unreadable parquet: ")


def test_refine_of_a_corrupt_detections_parquet_names_the_file(tmp_path):
    df = dataset_frame(150)
    df = df.assign(confidence=0.9, prompt=df["prompt"], seed=df["seed"], image_path="data/x.png", vlm="procedural",
                   detector="pixels")[list(DETECTIONS_SCHEMA)]
    path = tmp_path / "data" / DOMAIN / "detections.parquet"
    path.parent.mkdir(parents=True)
    corrupt_parquet(path, df, DETECTIONS_SCHEMA)
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")
    env = {**os.environ, "LVD_ROOT": str(tmp_path), "LVD_TRACKING": "0"}
    res = subprocess.run([sys.executable, str(ROOT / "stages" / "refine.py"), "--domain", DOMAIN,
                          "--params", str(ROOT / "params.yaml")],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert res.returncode == 2, res.stderr
    assert one_line(res.stderr).startswith(f"refine: error: {path}: unreadable parquet: "), res.stderr
    assert not (tmp_path / "data" / DOMAIN / "refined.parquet").exists()


# ----------------------------------------------------------------------------- 4. malformed dataset.json


def stats_doc() -> dict:
    variant = {"split_scenes": {"train": 10, "val": 2, "test": 3}, "objects_per_scene": {"mean": 4.5, "min": 2, "max": 7},
               "handedness_rate": 0.9, "functional_accuracy": 0.8, "no_overlap_rate": 1.0, "source_scenes": 12,
               "diversity_m": None}
    return {"variants": {"full": variant, "no_llm": dict(variant, objects_per_scene={"mean": None, "min": None,
                                                                                    "max": None})},
            "dropped": {"full": {"outside_workspace": 1}, "no_llm": {}}}


@pytest.mark.parametrize("content", [
    b"{not json", b"\xff\xfe{}", b"[1, 2]", b"3", b'{"variants": 3}', b'{"variants": {"full": {}}, "dropped": {}}',
    b"[" * 100_000,
    json.dumps({**stats_doc(), "dropped": {"full": {}}}).encode(),  # no dropped entry of no_llm
    json.dumps({"variants": {"full": {**stats_doc()["variants"]["full"], "split_scenes": {"train": "10", "val": 2,
                                                                                           "test": 3}}},
                "dropped": {"full": {}}}).encode(),
    json.dumps({"variants": {"full": {**stats_doc()["variants"]["full"], "objects_per_scene": {"mean": "4.5", "min": 2,
                                                                                                "max": 7}}},
                "dropped": {"full": {}}}).encode(),
], ids=["not-json", "not-utf8", "list", "number", "variants-number", "variant-empty", "deep", "dropped-missing",
        "count-string", "mean-string"])
def test_stats_of_a_malformed_dataset_json_names_the_file(tmp_path, monkeypatch, capsys, content):
    path = tmp_path / "reports" / "domains" / DOMAIN / "dataset.json"
    path.parent.mkdir(parents=True)
    path.write_bytes(content)
    monkeypatch.setenv("LVD_ROOT", str(tmp_path))
    assert main(["data", "stats", "--domain", DOMAIN]) == 2
    assert one_line(capsys.readouterr().err).startswith(f"lvd data: error: {path}: ")


def test_stats_of_a_fifo_or_folder_dataset_json_names_it(tmp_path, monkeypatch, capsys):
    path = tmp_path / "reports" / "domains" / DOMAIN / "dataset.json"
    path.parent.mkdir(parents=True)
    monkeypatch.setenv("LVD_ROOT", str(tmp_path))
    os.mkfifo(path)
    assert call_bounded(main, ["data", "stats", "--domain", DOMAIN], unblock=lambda: open_fifo_writer(path)) == 2
    assert one_line(capsys.readouterr().err) == f"lvd data: error: {path}: not a regular file (a FIFO)"
    path.unlink()
    path.mkdir()
    assert main(["data", "stats", "--domain", DOMAIN]) == 2
    assert one_line(capsys.readouterr().err) == f"lvd data: error: {path}: not a regular file (a directory)"


def test_stats_of_a_well_formed_dataset_json_is_the_table(tmp_path, monkeypatch, capsys):
    from lvdiffusor.dataset_variants import statistics_table

    path = tmp_path / "reports" / "domains" / DOMAIN / "dataset.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(stats_doc()))
    monkeypatch.setenv("LVD_ROOT", str(tmp_path))
    assert main(["data", "stats", "--domain", DOMAIN]) == 0
    assert capsys.readouterr().out == statistics_table({DOMAIN: stats_doc()}) + "\n"
    # And the project's own dataset.json files, where the pipeline has written them.
    monkeypatch.setenv("LVD_ROOT", str(ROOT))
    names = [p.parent.name for p in sorted((ROOT / "reports" / "domains").glob("*/dataset.json"))]
    if names:
        assert main(["data", "stats", "--domain", *names]) == 0
        expected = {n: json.loads((ROOT / "reports" / "domains" / n / "dataset.json").read_text()) for n in names}
        assert capsys.readouterr().out == statistics_table(expected) + "\n"


# ----------------------------------------------------------------------------- 5. stage overrides


@pytest.fixture(scope="module")
def conf_root(tmp_path_factory):
    """A project root holding only conf/ (what Hydra composes): a stage that got past its overrides
    would write here, never into the working tree."""
    root = tmp_path_factory.mktemp("overrides")
    shutil.copytree(ROOT / "conf", root / "conf")
    (root / "dvc.yaml").write_text("stages: {}\n")
    return root


@pytest.mark.parametrize("overrides, expected", [
    (["nosuch.key=1"], ["'nosuch.key'", "+nosuch.key=1"]),
    (["-m", "nosuch.key=1,2"], ["'nosuch.key'", "+nosuch.key"]),
    (["vlm=nosuch"], ["vlm/nosuch", "procedural"]),
    (["foo=["], ["foo=["]),
    (["+train.lr=1"], ["train.lr"]),
], ids=["unknown-key", "unknown-key-multirun", "unknown-group-option", "bad-grammar", "append-existing"])
def test_a_bad_stage_override_is_one_line_naming_it(conf_root, overrides, expected):
    before = sorted(p.relative_to(conf_root) for p in conf_root.rglob("*"))
    env = {**os.environ, "LVD_ROOT": str(conf_root), "LVD_TRACKING": "0"}
    env.pop("HYDRA_FULL_ERROR", None)
    res = subprocess.run([sys.executable, str(ROOT / "stages" / "prompts.py"), "--domain", DOMAIN, *overrides],
                         cwd=conf_root, env=env, capture_output=True, text=True, timeout=240)
    assert res.returncode == 2, res.stderr
    line = one_line(res.stderr)
    assert line.startswith("prompts: error: ") and all(e in line for e in expected), line
    assert "HYDRA_FULL_ERROR" not in line
    # Nothing is written (in a multirun, only Hydra's own sweep folder, made before a job composes).
    after = [p for p in sorted(p.relative_to(conf_root) for p in conf_root.rglob("*")) if p.parts[0] != "multirun"]
    assert after == before
    shutil.rmtree(conf_root / "multirun", ignore_errors=True)


JOB_ERROR = """
import os, sys
from pathlib import Path
from omegaconf.errors import ConfigAttributeError
from lvdiffusor.jobs.pipeline import _run_hydra

def job(cfg):
    print("env in job:", os.environ.get("HYDRA_FULL_ERROR"), flush=True)
    raise ConfigAttributeError("a bug of the job")

_run_hydra("prompts", Path(sys.argv[1]), ["seeds=[0]"], job)
"""


def test_an_error_of_the_job_itself_is_not_taken_for_a_bad_override(conf_root):
    env = {**os.environ, "LVD_ROOT": str(conf_root), "LVD_TRACKING": "0"}
    env.pop("HYDRA_FULL_ERROR", None)
    res = subprocess.run([sys.executable, "-c", JOB_ERROR, str(conf_root)], cwd=conf_root, env=env, capture_output=True,
                         text=True, timeout=240)
    assert res.returncode == 1 and "a bug of the job" in res.stderr and "prompts: error:" not in res.stderr, res.stderr
    assert "env in job: None" in res.stdout  # the job sees the user's environment
