"""Issue 28, tracebacks and unclear lines: every case below is one line, `lvd CMD: error: ...`,
exit 2, that says what is wrong; an id or category from the input is quoted and cut
(errors.quote_id), never echoed raw."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from lvdiffusor.cli import main


def quote_id(name: str) -> str:
    from lvdiffusor.errors import quote_id as quote  # imported here: each test fails alone without it

    return quote(name)

ROOT = Path(__file__).resolve().parents[1]
PLATE = {"category": "plate", "width": 0.26, "height": 0.26, "x": 0.0, "y": 0.0}
BIG_PLATE = {"category": "plate", "width": 0.9, "height": 0.6}


def _error_line(capsys, argv) -> str:
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err[-2000:]
    assert err.startswith(f"lvd {argv[0]}: error: "), err
    assert "\x1b" not in err and len(err) < 600, err[:600]
    return err


def _sample_argv(tmp_path, model, src):
    return ["sample", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(tmp_path / "o.json"),
            "--model", str(model), "--solver", "heun"]


def _write(tmp_path, doc, name="in.json") -> Path:
    src = tmp_path / name
    src.write_text(json.dumps(doc))
    return src


# --- the helper -----------------------------------------------------------------------------


def test_quote_id_keeps_plain_ids_and_quotes_and_cuts_the_rest():
    assert quote_id("s1") == "s1" and quote_id("scene 7") == "scene 7"
    assert quote_id("a\nb") == "'a\\nb'" and "\x1b" not in quote_id("\x1b[31mred")
    assert quote_id("") == "''" and quote_id(" s") == "' s'"
    long = quote_id("x" * 10_000_000)
    assert len(long) < 100 and long.endswith("(10,000,000 characters)") and "..." in long


# --- lvd render -----------------------------------------------------------------------------


RENDER_BAD = {
    "100k-deep JSON": ("[" * 100_000 + "]" * 100_000, "not valid JSON: nested too deeply"),
    "5,000-digit integer": ('{"scenes": [{"id": "s1", "objects": [{"category": "plate", "width": 1' + "0" * 5000
                            + ', "height": 0.2, "x": 0, "y": 0}]}]}', "not valid JSON: Exceeds the limit"),
    "4,000-digit integer": ('{"scenes": [{"id": "s1", "objects": [{"category": "plate", "width": 1' + "0" * 4000
                            + ', "height": 0.2, "x": 0, "y": 0}]}]}',
                            "field 'width' must be a finite number, got an integer of 4001 digits"),
    "UTF-16": (json.dumps({"scenes": [{"id": "s1", "objects": [PLATE]}]}).encode("utf-16"), "UTF-16"),
    "UTF-32": (json.dumps({"scenes": [{"id": "s1", "objects": [PLATE]}]}).encode("utf-32"), "UTF-32"),
    "not UTF-8": (b'{"scenes": [{"id": "\xff\xfe\xfa", "objects": []}]}', "not UTF-8"),
}


@pytest.mark.parametrize("case", sorted(RENDER_BAD))
def test_render_bad_files_are_one_line(tmp_path, capsys, case):
    raw, needle = RENDER_BAD[case]
    src = tmp_path / "bad.json"
    src.write_bytes(raw if isinstance(raw, bytes) else raw.encode())
    err = _error_line(capsys, ["render", "--domain", "dinner_vanilla", "--input", str(src),
                               "--output", str(tmp_path / "o.png")])
    assert "bad.json" in err and needle in err, err
    assert not (tmp_path / "o.png").exists()


def test_render_ncols_zero_is_one_line(tmp_path, capsys):
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [PLATE]}]})
    err = _error_line(capsys, ["render", "--domain", "dinner_vanilla", "--input", str(src),
                               "--output", str(tmp_path / "o.png"), "--ncols", "0"])
    assert "--ncols must be 1 to" in err


def test_render_draws_ids_as_text_not_mathtext(tmp_path, capsys):
    src = _write(tmp_path, {"scenes": [{"id": "$\\foo{$", "objects": [PLATE]}, {"id": "a$x^$b", "objects": [PLATE]}]})
    assert main(["render", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(tmp_path / "o.png")]) == 0


# --- lvd execute ----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", ["-1", str(2**70), str(2**63)])
def test_execute_seed_out_of_range_is_one_line(tmp_path, capsys, small_model_path, seed):
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [PLATE]}]})
    err = _error_line(capsys, ["execute", "--domain", "dinner_vanilla", "--input", str(src), "--model",
                               str(small_model_path), "--seed", seed])
    assert "--seed must be 0 to 2**63 - 1" in err and seed in err


@pytest.fixture(scope="module")
def office_model_path(tmp_path_factory, office):
    import torch
    from test_diffusion import SMALL

    from lvdiffusor.diffusion import new_model, save_model

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("office-model") / "full.pt"
    save_model(path, new_model(office.name, office.categories, office.ws, office.max_objects, SMALL, "cpu"))
    return path


def test_execute_with_a_model_of_another_domain_names_both(tmp_path, capsys, office_model_path):
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [PLATE]}]})
    err = _error_line(capsys, ["execute", "--domain", "dinner_vanilla", "--input", str(src),
                               "--model", str(office_model_path)])
    assert "is a model of domain 'office_vanilla', not 'dinner_vanilla'" in err and "vocabulary" not in err


# --- lvd sample -----------------------------------------------------------------------------


def test_sample_unknown_domain_names_the_known_ones(tmp_path, capsys):
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [PLATE]}]})
    err = _error_line(capsys, ["sample", "--domain", "nosuch", "--input", str(src), "--output", str(tmp_path / "o.json")])
    assert "unknown domain 'nosuch'" in err and "dinner_vanilla" in err and "office_vanilla" in err
    assert "model file not found" not in err


FIT_BAD = {
    "two plates as big as the table": [BIG_PLATE, BIG_PLATE],
    "two half-tables and a fork": [dict(BIG_PLATE, width=0.5), dict(BIG_PLATE, width=0.45),
                                   {"category": "fork", "width": 0.03, "height": 0.18}],
    "posed but overlapping": [dict(BIG_PLATE, x=0.0, y=0.0), dict(BIG_PLATE, width=0.3, height=0.3, x=0.1, y=0.1)],
}


@pytest.mark.parametrize("case", sorted(FIT_BAD))
def test_sample_refuses_objects_that_fit_alone_but_not_together(tmp_path, capsys, small_model_path, case):
    src = _write(tmp_path, {"scenes": [{"id": "ok", "objects": [PLATE]}, {"id": "s2", "objects": FIT_BAD[case]}]})
    err = _error_line(capsys, _sample_argv(tmp_path, small_model_path, src))
    assert "scene s2" in err and "do not fit together" in err and "0.9 m x 0.6 m workspace" in err, err
    assert not (tmp_path / "o.json").exists()


def test_sample_takes_objects_that_fit_together(tmp_path, small_model_path):
    """Two boxes that fill the table side by side, where they stand, fit (no packing is tried)."""
    halves = [dict(BIG_PLATE, width=0.45, x=-0.225, y=0.0), dict(BIG_PLATE, width=0.45, x=0.225, y=0.0)]
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": halves}, {"id": "s2", "objects": [PLATE, PLATE]}]})
    assert main(_sample_argv(tmp_path, small_model_path, src)) == 0


def test_sample_fit_check_is_the_one_execute_makes():
    """The check is sim.arrange's packing, imported, not a copy of it."""
    import inspect

    from lvdiffusor.commands import sample

    source = inspect.getsource(sample)
    assert "cluttered_arrangement" in source and "check_initial" in source


def _torch_file(obj) -> bytes:
    import io

    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


@pytest.mark.parametrize("content, needle", [
    (b"hello\n", "not a readable model file"),
    (pickle.dumps({"a": object}, protocol=4), "not a readable model file"),
    (pickle.dumps([1, 2, 3]), "not a readable model file"),
    (pickle.dumps([1, 2, 3], protocol=2), "not a readable model file"),
    ("torch", "not an LVDiffusor goal model file"),
])
def test_sample_non_model_file_gives_no_unsafe_hint(tmp_path, capsys, content, needle):
    model = tmp_path / "m.pt"
    model.write_bytes(_torch_file({"weights": [1, 2]}) if content == "torch" else content)
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [PLATE]}]})
    err = _error_line(capsys, _sample_argv(tmp_path, model, src))
    assert needle in err and "weights_only" not in err and "arbitrary code" not in err, err


def test_sample_non_model_file_is_one_line_in_a_real_process(tmp_path):
    model = tmp_path / "m.pt"
    model.write_bytes(pickle.dumps({"a": object}, protocol=4))
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [PLATE]}]})
    proc = subprocess.run([sys.executable, "-m", "lvdiffusor.cli", *_sample_argv(tmp_path, model, src)],
                          capture_output=True, text=True, timeout=240, cwd=ROOT, check=False)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "weights_only" not in proc.stderr


# --- ids and categories in messages ---------------------------------------------------------


NASTY = {"newline": "s\nlvd sample: all good", "ansi": "\x1b[31mred\x1b[0m", "10 MB": "s" * 10_000_000}


def _cases(sid: str) -> dict[str, tuple[list, str]]:
    """Scene files whose error names the scene `sid`, by the layer that finds the fault."""
    return {
        "scene file (missing width)": ([{"id": sid, "objects": [{"category": "plate", "height": 0.2}]}], "'width'"),
        "scene file (repeated id)": ([{"id": sid, "objects": [PLATE]}, {"id": sid, "objects": [PLATE]}], "repeats"),
        "model (unknown category)": ([{"id": sid, "objects": [dict(PLATE, category="teapot")]}], "teapot"),
        "model (too big)": ([{"id": sid, "objects": [dict(PLATE, width=2.0)]}], "does not fit the"),
        "fit together": ([{"id": sid, "objects": [BIG_PLATE, BIG_PLATE]}], "do not fit together"),
    }


@pytest.mark.parametrize("kind", sorted(NASTY))
@pytest.mark.parametrize("case", sorted(_cases("x")))
def test_sample_quotes_and_cuts_ids(tmp_path, capsys, small_model_path, kind, case):
    sid = NASTY[kind]
    scenes, needle = _cases(sid)[case]
    src = _write(tmp_path, {"scenes": scenes})
    err = _error_line(capsys, _sample_argv(tmp_path, small_model_path, src))
    assert f"scene {quote_id(sid)}" in err and needle in err, err[:600]


@pytest.mark.parametrize("kind", sorted(NASTY))
def test_sample_quotes_and_cuts_categories(tmp_path, capsys, small_model_path, kind):
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [dict(PLATE, category=NASTY[kind])]}]})
    err = _error_line(capsys, _sample_argv(tmp_path, small_model_path, src))
    assert "scene s1: object 0" in err and quote_id(NASTY[kind]) in err, err[:600]


@pytest.mark.parametrize("kind", sorted(NASTY))
@pytest.mark.parametrize("where", ["objects", "category", "sample"])
def test_render_quotes_and_cuts_ids(tmp_path, capsys, kind, where):
    sid = NASTY[kind]
    scene = {"objects": {"id": sid, "objects": []},
             "category": {"id": sid, "objects": [dict(PLATE, category="teapot")]},
             "sample": {"id": sid, "samples": [[]]}}[where]
    src = _write(tmp_path, {"scenes": [scene]})
    err = _error_line(capsys, ["render", "--domain", "dinner_vanilla", "--input", str(src),
                               "--output", str(tmp_path / "o.png")])
    assert f"scene {quote_id(sid)}" in err, err[:600]


@pytest.mark.parametrize("kind", sorted(NASTY))
def test_render_quotes_an_unknown_category_and_scene(tmp_path, capsys, kind):
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [dict(PLATE, category=NASTY[kind])]}]})
    argv = ["render", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(tmp_path / "o.png")]
    assert quote_id(NASTY[kind]) in _error_line(capsys, argv)
    src = _write(tmp_path, {"scenes": [{"id": "s1", "objects": [PLATE]}]})
    assert quote_id(NASTY[kind]) in _error_line(capsys, [*argv, "--scene", NASTY[kind]])


@pytest.mark.parametrize("kind", sorted(NASTY))
def test_execute_quotes_and_cuts_ids(tmp_path, capsys, small_model_path, kind):
    sid = NASTY[kind]
    argv = ["execute", "--domain", "dinner_vanilla", "--model", str(small_model_path), "--input"]
    src = _write(tmp_path, {"scenes": [{"id": sid, "objects": [dict(PLATE, category="teapot")]}]})
    assert f"scene {quote_id(sid)}: object 0: category 'teapot'" in _error_line(capsys, [*argv, str(src)])
    # the simulator's own check (no room to arrange them) names the scene too
    src = _write(tmp_path, {"scenes": [{"id": sid, "objects": [BIG_PLATE, BIG_PLATE]}]})
    assert f"scene {quote_id(sid)}" in _error_line(capsys, [*argv, str(src)])
