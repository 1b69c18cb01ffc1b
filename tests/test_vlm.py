"""The VLM: the procedural renderer (determinism, what it draws, its mistakes), the runner and
the imagine stage, and the SDXL backend with stand-in and tiny pipelines."""

from __future__ import annotations

import io
import json
import math
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ROOT
from PIL import Image

from lvdiffusor.config import to_dict
from lvdiffusor.data import LAYOUT_SCHEMA, read_table
from lvdiffusor.functional import check_rules, has_collision
from lvdiffusor.jobs.imagine import imagine_prompts
from lvdiffusor.prompting import make_prompts, parse_prompt
from lvdiffusor.scene import PixelFrame, Scene, SceneObject
from lvdiffusor.vlm import GeneratedImage, VlmError, VlmSetupError, draw, load_vlm_config, make_vlm
from lvdiffusor.vlm.procedural import MISTAKES, ErrorRates, ProceduralVlm, imagine_layout
from lvdiffusor.vlm.sdxl import SdxlVlm, crop_to_aspect, load_pipeline, pick_device

DINNER_PROMPT = (
    "Realistic photo of a tidy dinner table place setting with one plate, one fork, one knife, "
    "one spoon, one glass, one cup, one saucer, left-handed layout, top-down."
)


def png_bytes(image: Image.Image) -> bytes:
    buf = io.BytesIO()
    image.save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


@pytest.fixture(scope="module")
def vlm_cfg(params):
    return to_dict(params.vlm)


def no_mistakes(**kw) -> ErrorRates:
    """Returns conf/vlm/procedural.yaml's rates with every mistake off (the noise kept), then `kw`."""
    from omegaconf import OmegaConf

    errors = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "vlm" / "procedural.yaml"))["errors"]
    return ErrorRates(**{**errors, **dict.fromkeys(MISTAKES, 0.0), **kw})


def sample(domain, n, seed=0):
    """Returns n prompt rows of the domain (from several params seeds if one set is short)."""
    import pandas as pd

    tables, have = [], 0
    while have < n:
        tables.append(make_prompts(domain, seed + len(tables)))
        have += len(tables[-1])
    return pd.concat(tables, ignore_index=True).head(n)


# --- the procedural renderer ------------------------------------------------------------------


def test_same_prompt_and_seed_give_the_same_png(vlm_cfg, dinner_left):
    a = make_vlm(vlm_cfg, dinner_left).generate([DINNER_PROMPT], [123])[0]
    draw.table_texture.cache_clear()
    draw._noise_image.cache_clear()
    b = make_vlm(vlm_cfg, dinner_left).generate([DINNER_PROMPT], [123])[0]
    assert png_bytes(a.image) == png_bytes(b.image)
    assert a.truth == b.truth
    c = make_vlm(vlm_cfg, dinner_left).generate([DINNER_PROMPT], [124])[0]
    assert png_bytes(c.image) != png_bytes(a.image)
    diff = np.abs(np.asarray(a.image, dtype=int) - np.asarray(c.image, dtype=int)).mean()
    assert diff > 5  # not just other noise: another table, light and layout


def test_image_covers_exactly_the_workspace(vlm_cfg, domains):
    expected = {"dinner": (360, 240), "office": (560, 320)}
    for domain in domains.values():
        g = make_vlm(vlm_cfg, domain).generate(list(sample(domain, 1)["prompt"]), [1])[0]
        assert g.image.size == expected[domain.scenario] == PixelFrame(domain.ws, 400).size_px
        assert g.image.mode == "RGB"
        assert PixelFrame.for_image(domain.ws, g.image.size[0]).pixels_per_metre == pytest.approx(400)


def test_truth_lies_inside_the_workspace_with_sizes_in_range(vlm_cfg, domains, photos):
    for domain in domains.values():
        rates = ErrorRates(**vlm_cfg["errors"])
        ws = domain.ws
        for row in sample(domain, 150).itertuples():
            objects, _ = imagine_layout(parse_prompt(row.prompt, domain), domain, photos[domain.scenario], rates,
                                        np.random.default_rng(row.seed))
            for o in objects:
                assert ws.contains(o), (row.scene_id, o)
                spec = domain.vocabulary[o.category]
                assert spec.width[0] <= o.width <= spec.width[1] and spec.height[0] <= o.height <= spec.height[1]


def test_counts_follow_the_prompt_and_the_mistakes(vlm_cfg, domains, photos):
    rates = ErrorRates(**vlm_cfg["errors"])
    for domain in domains.values():
        for row in sample(domain, 100).itertuples():
            parsed = parse_prompt(row.prompt, domain)
            objects, mistakes = imagine_layout(parsed, domain, photos[domain.scenario], rates, np.random.default_rng(row.seed))
            expected = (
                sum(parsed.counts.values())
                - ("missing_object" in mistakes)
                + ("duplicate_object" in mistakes)
                + ("unexpected_object" in mistakes)
            )
            assert len(objects) == expected
            extra = [o.category for o in objects if o.category not in parsed.counts]
            assert len(extra) == ("unexpected_object" in mistakes)


def test_error_rates_are_roughly_honoured(vlm_cfg, dinner_left, office, photos):
    rates = ErrorRates(**vlm_cfg["errors"])
    n = 300
    for domain in (dinner_left, office):
        seen = {m: 0 for m in MISTAKES}
        for row in sample(domain, n, seed=11).itertuples():
            _, mistakes = imagine_layout(parse_prompt(row.prompt, domain), domain, photos[domain.scenario], rates,
                                         np.random.default_rng(row.seed))
            for m in mistakes:
                seen[m] += 1
        for m in MISTAKES:
            if m == "askew":
                continue  # a rate per object, not per scene: tests/test_vlm_orientation.py
            p = getattr(rates, m) if (m != "ignore_handedness" or domain.handedness == "left") else 0.0
            tol = 4.5 * math.sqrt(max(p * (1 - p), 0.01) / n)  # loose: a fair run fails ~1 in 10^5
            assert abs(seen[m] / n - p) <= tol, (domain.name, m, seen[m] / n, p)


def test_left_handed_prompts_draw_right_handed_layouts_mostly(vlm_cfg, domains, photos):
    """The paper's observation: asked for left-handed, the VLM draws right-handed anyway."""
    rates = no_mistakes(ignore_handedness=ErrorRates(**vlm_cfg["errors"]).ignore_handedness)
    for scenario, handed_rule in (("dinner", "fork_non_dominant_of_plate"), ("office", "mouse_dominant_of_keyboard")):
        left, right = domains[f"{scenario}_lefthanded"], domains[f"{scenario}_vanilla"]
        n, right_handed, consistent = 300, 0, 0
        for row in sample(left, n, seed=5).itertuples():
            objects, _ = imagine_layout(parse_prompt(row.prompt, left), left, photos[left.scenario], rates,
                                        np.random.default_rng(row.seed))
            scene = Scene(row.scene_id, objects)
            as_right, as_left = check_rules(scene, right), check_rules(scene, left)
            right_handed += as_right[handed_rule]
            # Without sloppiness a layout keeps one hand's placement of the objects every photo
            # puts on one side (fork and knife; mouse), nearly always.
            always = [r for r in HANDED[scenario] if r in as_right]
            consistent += all(as_right[r] for r in always) or all(as_left[r] for r in always)
        p = rates.ignore_handedness
        assert abs(right_handed / n - p) <= 4.5 * math.sqrt(p * (1 - p) / n), (scenario, right_handed / n)
        assert consistent / n >= 0.97, (scenario, consistent / n)


# The rules every photo convention keeps (their objects have one mode), and some each breaks.
HANDED = {"dinner": ("fork_non_dominant_of_plate", "knife_dominant_of_plate"),
          "office": ("mouse_dominant_of_keyboard", "monitor_behind_keyboard")}


def test_the_tidy_prior_follows_its_photos_not_the_rules(domains, photos):
    """The prior keeps a rule as often as its photo conventions happen to: always where every
    mode agrees with it, in part where a mode departs (the phone by the mouse, the glass straight
    above the plate, the bowl on the plate). Its overlaps are the photos' resting pairs only."""
    rates = no_mistakes()
    for domain in domains.values():
        rows = sample(domain, 300, seed=2)
        kept: dict[str, list[bool]] = {}
        functional = 0
        for row in rows.itertuples():
            objects, mistakes = imagine_layout(parse_prompt(row.prompt, domain), domain, photos[domain.scenario], rates,
                                               np.random.default_rng(row.seed))
            assert mistakes == ()
            scene = Scene(row.scene_id, objects)
            rules = check_rules(scene, domain)
            for label, ok in rules.items():
                kept.setdefault(label, []).append(ok)
            functional += all(rules.values())
        for label in HANDED[domain.scenario]:
            assert np.mean(kept[label]) >= 0.99, (domain.name, label)
        broken = {label for label, v in kept.items() if np.mean(v) < 0.9}
        expected = {"dinner": {"bowl_behind_plate", "glass_dominant_of_plate", "spoon_dominant_of_knife"},
                    "office": {"phone_non_dominant_of_keyboard", "notebook_non_dominant_of_keyboard",
                               "mug_dominant_of_keyboard", "book_non_dominant_of_keyboard"}}[domain.scenario]
        assert expected <= broken, (domain.name, {k: round(float(np.mean(v)), 3) for k, v in kept.items()})
        assert 0.2 <= functional / len(rows) <= 0.9, (domain.name, functional / len(rows))


def test_the_photos_phone_lies_by_the_mouse_as_often_as_its_mode_says(office, photos):
    """A mode's p is honoured: the office photos put the phone by the mouse half the time."""
    rates = no_mistakes()
    p = next(m.p for m in photos["office"].objects["phone"] if m.side == "right")
    n = by_mouse = 0
    for row in sample(office, 400, seed=8).itertuples():
        objects, _ = imagine_layout(parse_prompt(row.prompt, office), office, photos["office"], rates,
                                    np.random.default_rng(row.seed))
        keyboard = next(o for o in objects if o.category == "keyboard")
        for o in objects:
            if o.category == "phone":
                n += 1
                by_mouse += o.x > keyboard.x
    assert n >= 100
    assert abs(by_mouse / n - p) <= 4.5 * math.sqrt(p * (1 - p) / n), (by_mouse / n, p)


def test_the_prior_reads_no_rule_swapping_the_rules_changes_nothing(dinner, photos):
    """The stand-in's world is its photos: a domain whose every side rule is swapped gets the
    very same layouts (the prior, its sizes and its relaxation read no rule)."""
    swapped_rules = [r.model_copy(update={"side": {"dominant": "non_dominant", "non_dominant": "dominant"}[r.side]})
                     if r.side else r for r in dinner.rules]
    swapped = dinner.model_copy(update={"rules": swapped_rules})
    rates = no_mistakes()
    for row in sample(dinner, 40, seed=3).itertuples():
        a, _ = imagine_layout(parse_prompt(row.prompt, dinner), dinner, photos["dinner"], rates, np.random.default_rng(row.seed))
        b, _ = imagine_layout(parse_prompt(row.prompt, swapped), swapped, photos["dinner"], rates,
                              np.random.default_rng(row.seed))
        assert a == b


def test_sloppy_scenes_break_rules_or_overlap_more_often(dinner, photos):
    tidy, sloppy = no_mistakes(), no_mistakes(sloppy=1.0)
    broken = {"tidy": 0, "sloppy": 0}
    for row in sample(dinner, 120, seed=4).itertuples():
        parsed = parse_prompt(row.prompt, dinner)
        for name, rates in (("tidy", tidy), ("sloppy", sloppy)):
            objects, _ = imagine_layout(parsed, dinner, photos[dinner.scenario], rates, np.random.default_rng(row.seed))
            scene = Scene("s", objects)
            broken[name] += has_collision(scene, dinner) or not all(check_rules(scene, dinner).values())
    assert broken["sloppy"] >= broken["tidy"] + 25, broken


@pytest.mark.parametrize("scenario", ["dinner", "office"])
def test_every_silhouette_fills_its_box(domains, scenario):
    """The box of an object's pixels is its footprint (what the detector relies on)."""
    domain = domains[f"{scenario}_vanilla"]
    frame = PixelFrame(domain.ws, 400)
    for category, spec in domain.vocabulary.items():
        for seed in range(4):
            obj = SceneObject(category, float(np.mean(spec.width)), float(np.mean(spec.height)), 0.031, -0.017)
            with_obj = np.asarray(draw.render([obj], frame, scenario, np.random.default_rng(seed), 0.0), dtype=int)
            empty = np.asarray(draw.render([], frame, scenario, np.random.default_rng(seed), 0.0), dtype=int)
            vs, us = np.nonzero(np.abs(with_obj - empty).max(axis=2) > 36)
            drawn = np.array([us.min(), vs.min(), us.max() + 1, vs.max() + 1])
            assert np.abs(drawn - np.array(frame.object_to_box(obj))).max() <= 1.5, (category, seed, drawn)


def test_bad_error_rates_are_named(vlm_cfg, dinner):
    with pytest.raises(VlmSetupError, match="errors.sloppy"):
        ProceduralVlm({**vlm_cfg, "errors": {**vlm_cfg["errors"], "sloppy": 1.5}}, dinner)
    with pytest.raises(VlmSetupError, match="typo"):
        ProceduralVlm({**vlm_cfg, "errors": {**vlm_cfg["errors"], "typo": 0.1}}, dinner)
    with pytest.raises(VlmSetupError, match="vlm.name: must be one of .*, got 'dalle'"):
        make_vlm({"_target_": "lvdiffusor.vlm.procedural.ProceduralVlm", "name": "dalle"}, dinner)


def test_photo_conventions_come_from_the_file_params_name(vlm_cfg, dinner, tmp_path):
    """params.yaml names the conventions' file (DVC tracks it by its hash); the file's blocks are what
    the VLM lays out by, an inline mapping works as well, and a bad file is one line naming it."""
    import yaml

    assert vlm_cfg["conventions"] == "conf/vlm/conventions/photos.yaml"
    text = (ROOT / vlm_cfg["conventions"]).read_text()
    inline = yaml.safe_load(text)
    assert load_vlm_config(vlm_cfg).conventions == load_vlm_config({**vlm_cfg, "conventions": inline}).conventions
    rows = sample(dinner, 4)
    drawn = [make_vlm({**vlm_cfg, "conventions": c}, dinner).generate(list(rows.prompt), [int(s) for s in rows.seed])
             for c in (vlm_cfg["conventions"], inline)]
    assert [g.truth for g in drawn[0]] == [g.truth for g in drawn[1]]
    assert [png_bytes(g.image) for g in drawn[0]] == [png_bytes(g.image) for g in drawn[1]]
    # an absolute path of another world: a fork that photos put on the right
    moved = yaml.safe_load(text)
    moved["dinner"]["objects"]["fork"][0]["side"] = "right"
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(moved))
    mine = load_vlm_config({**vlm_cfg, "conventions": str(tmp_path / "mine.yaml")}).conventions
    assert mine["dinner"].objects["fork"][0].side == "right"
    with pytest.raises(VlmSetupError, match=r"vlm.conventions: .*nowhere.yaml: file not found"):
        make_vlm({**vlm_cfg, "conventions": "conf/vlm/conventions/nowhere.yaml"}, dinner)
    (tmp_path / "broken.yaml").write_text("dinner: [unclosed\n")
    with pytest.raises(VlmSetupError, match=r"broken.yaml: not a readable YAML file"):
        make_vlm({**vlm_cfg, "conventions": str(tmp_path / "broken.yaml")}, dinner)
    moved["dinner"]["objects"]["fork"][0]["p"] = "often"
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(moved))
    with pytest.raises(VlmSetupError, match=r"bad.yaml: dinner.objects.fork.0.p: "):
        make_vlm({**vlm_cfg, "conventions": str(tmp_path / "bad.yaml")}, dinner)


def test_prompts_and_seeds_must_pair(vlm_cfg, dinner):
    with pytest.raises(VlmError, match="2 prompts but 1 seeds"):
        make_vlm(vlm_cfg, dinner).generate([DINNER_PROMPT, DINNER_PROMPT], [1])


# --- the runner and the stage ----------------------------------------------------------------


def test_runner_skips_and_counts_a_failing_scene(tmp_path, vlm_cfg, dinner, capsys):
    prompts = sample(dinner, 5).copy()
    prompts.loc[2, "prompt"] = prompts.loc[2, "prompt"].replace("one plate", "one teapot")
    # The procedural VLM cannot read a teapot in a dinner prompt: that scene alone fails.
    run = imagine_prompts(make_vlm(vlm_cfg, dinner), prompts, tmp_path, batch_size=4)
    bad = prompts.loc[2, "scene_id"]
    assert run.images == 4 and list(run.failures) == [bad]
    assert "teapot" in run.failures[bad]
    assert sorted(p.stem for p in tmp_path.glob("*.png")) == sorted(set(prompts["scene_id"]) - {bad})
    assert bad in capsys.readouterr().err
    assert [s.id for s in run.truth] == [s for s in prompts["scene_id"] if s != bad]
    assert run.metrics()["failures"] == 1


def test_runner_stops_on_an_image_that_cannot_be_saved(tmp_path, dinner):
    """A failed write is an error naming the file (issue 11), never a skipped scene."""
    import errno

    class Unsavable:
        def __init__(self, err):
            self.err = err

        def save(self, path, *args, **kwargs):
            Path(path).write_bytes(b"\x89PNG half")
            raise self.err

    class Backend:
        name = "stand-in"

        def __init__(self, err):
            self.err = err

        def generate(self, prompts, seeds):
            return [GeneratedImage(Unsavable(self.err) if s == seeds[-1] else Image.new("RGB", (4, 4)), []) for s in seeds]

    prompts = sample(dinner, 3)
    last = prompts["scene_id"].iloc[-1]
    with pytest.raises(OSError, match="No space left on device") as info:
        imagine_prompts(Backend(OSError(errno.ENOSPC, "No space left on device")), prompts, tmp_path, batch_size=3)
    assert info.value.filename == str(tmp_path / f"{last}.png")
    assert not (tmp_path / f"{last}.png").exists()
    with pytest.raises(VlmError, match=f"scene {last}: the image cannot be saved as PNG: cannot encode"):
        imagine_prompts(Backend(OSError("cannot encode")), prompts, tmp_path, batch_size=3)


def test_runner_stops_when_the_backend_cannot_start(tmp_path, dinner):
    class Broken:
        name = "broken"

        def generate(self, prompts, seeds):
            raise VlmSetupError("vlm=sdxl needs diffusers")

    with pytest.raises(VlmSetupError, match="diffusers"):
        imagine_prompts(Broken(), sample(dinner, 3), tmp_path)


def test_imagine_stage_on_the_smoke_profile(tmp_path, smoke_params):
    from test_prompting import load_stage

    from lvdiffusor.domains import load_domain
    from lvdiffusor.paths import Paths

    domain = load_domain(smoke_params, "office_lefthanded")
    paths = Paths(tmp_path, domain.name)
    load_stage("prompts").prompts(0, domain, paths)
    run = load_stage("imagine").imagine(to_dict(smoke_params.vlm), domain, paths)
    prompts = read_table(paths.prompts, __import__("lvdiffusor.data", fromlist=["x"]).PROMPTS_SCHEMA)
    assert run.images == len(prompts) and not run.failures
    assert sorted(p.stem for p in paths.images.glob("*.png")) == sorted(prompts["scene_id"])
    truth = read_table(paths.vlm_truth, LAYOUT_SCHEMA)
    assert set(truth["scene_id"]) == set(prompts["scene_id"])
    split = dict(zip(prompts["scene_id"], prompts["split"]))
    assert all(truth["split"] == truth["scene_id"].map(split))
    report = json.loads((paths.reports / "imagine.json").read_text())
    assert report["images"] == len(prompts) and report["failures"] == 0
    assert report["mistakes"]["ignore_handedness"] >= 1 and report["images_per_s"] > 0
    with Image.open(paths.images / f"{prompts['scene_id'].iloc[0]}.png") as im:
        assert im.size == (560, 320)


# --- SDXL -----------------------------------------------------------------------------------


class StandInPipeline:
    """Answers like a diffusers text-to-image pipeline: a square image per prompt whose colour
    is drawn from the generator given for it, and records every call."""

    def __init__(self):
        self.calls = []

    def __call__(self, prompt, generator, height, width, **kwargs):
        import torch

        self.calls.append({"prompt": list(prompt), "seeds": [g.initial_seed() for g in generator], **kwargs})
        images = []
        for g in generator:
            colour = tuple(int(v) for v in torch.randint(0, 256, (3,), generator=g))
            im = Image.new("RGB", (width, height), colour)
            im.putpixel((0, height // 2), (255, 0, 0))  # marks the left edge, to see the crop
            images.append(im)
        return SimpleNamespace(images=images)


@pytest.fixture
def sdxl_cfg(root):
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(root / "conf" / "vlm" / "sdxl.yaml"))


def test_sdxl_batches_with_one_generator_per_image(sdxl_cfg, dinner):
    pipe = StandInPipeline()
    vlm = make_vlm(sdxl_cfg, dinner)
    vlm._pipe = pipe
    out = vlm.generate([f"prompt {i}" for i in range(6)], [10, 11, 12, 13, 14, 15])
    assert [c["seeds"] for c in pipe.calls] == [[10, 11, 12, 13], [14, 15]]
    assert pipe.calls[0]["num_inference_steps"] == sdxl_cfg["num_inference_steps"]
    assert pipe.calls[0]["output_type"] == "pil"
    assert all(g.truth is None for g in out)
    assert all(g.image.size == (768, 512) for g in out)  # 768 square cropped to 0.9 x 0.6
    # The image of a seed does not depend on the batch it was drawn in.
    alone = SdxlVlm(sdxl_cfg, dinner, pipeline=StandInPipeline()).generate(["prompt 5"], [15])[0]
    assert alone.image.tobytes() == out[5].image.tobytes()
    assert out[0].image.getpixel((5, 5)) != out[1].image.getpixel((5, 5))


def test_sdxl_output_maps_onto_the_table(sdxl_cfg, office):
    cfg = {**sdxl_cfg, "pixels_per_metre": 400, "batch_size": 1}
    out = SdxlVlm(cfg, office, pipeline=StandInPipeline()).generate(["p"], [1])[0]
    assert out.image.size == PixelFrame(office.ws, 400).size_px == (560, 320)
    frame = PixelFrame.for_image(office.ws, out.image.size[0])
    assert frame.size_px == out.image.size


def test_crop_to_aspect():
    im = Image.new("RGB", (768, 768))
    assert crop_to_aspect(im, 1.5).size == (768, 512)
    assert crop_to_aspect(im, 1.75, (560, 320)).size == (560, 320)
    assert crop_to_aspect(Image.new("RGB", (900, 300)), 1.5).size == (450, 300)


def test_sdxl_loads_lazily_with_the_device_picked_at_run_time(sdxl_cfg, dinner):
    seen = {}

    def factory(cfg, device):
        seen["device"] = device
        return StandInPipeline()

    vlm = SdxlVlm({**sdxl_cfg, "device": "cpu"}, dinner, pipeline_factory=factory)
    assert seen == {}
    vlm.generate(["p"], [3])
    assert seen == {"device": "cpu"}


def test_sdxl_device_choice(monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(VlmSetupError, match="no GPU"):
        pick_device("cuda")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert pick_device("auto") == "cpu"
    assert any("no GPU" in str(w.message) for w in caught)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert pick_device("auto") == "cuda"


def test_sdxl_bad_settings_are_named(sdxl_cfg, dinner):
    with pytest.raises(VlmSetupError, match="resolution"):
        SdxlVlm({**sdxl_cfg, "resolution": 770}, dinner)


def test_sdxl_without_diffusers_says_so(sdxl_cfg):
    try:
        import diffusers  # noqa: F401
    except ImportError:
        with pytest.raises(VlmSetupError, match="needs diffusers, which is not installed"):
            load_pipeline(load_vlm_config(sdxl_cfg), "cpu")
    else:
        pytest.skip("diffusers is installed; the missing-library message cannot be shown")


def test_sdxl_missing_weights_are_named(sdxl_cfg, tmp_path, monkeypatch):
    pytest.importorskip("diffusers", reason="diffusers is not installed (optional extra `models`)")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(VlmSetupError, match="weights .* not found in vlm.local_path"):
        load_pipeline(load_vlm_config({**sdxl_cfg, "local_path": str(tmp_path / "nothing")}), "cpu")


def _tiny_sdxl_pipeline(tmp_path):
    """Returns a randomly initialised SDXL pipeline small enough to run in a test, offline."""
    import torch
    from diffusers import AutoencoderKL, EulerDiscreteScheduler, StableDiffusionXLPipeline, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTextModelWithProjection, CLIPTokenizer

    # A byte-level BPE vocabulary with no merges: every byte is a token (GPT-2's byte map).
    printable = [*range(ord("!"), ord("~") + 1), *range(ord("¡"), ord("¬") + 1), *range(ord("®"), ord("ÿ") + 1)]
    chars = [chr(b) for b in printable] + [chr(256 + k) for k in range(256 - len(printable))]
    vocab = {t: i for i, t in enumerate(chars + [c + "</w>" for c in chars] + ["<|startoftext|>", "<|endoftext|>"])}
    (tmp_path / "vocab.json").write_text(json.dumps(vocab))
    (tmp_path / "merges.txt").write_text("#version: 0.2\n")
    tokenizer = CLIPTokenizer(str(tmp_path / "vocab.json"), str(tmp_path / "merges.txt"), model_max_length=16)
    torch.manual_seed(0)
    text_cfg = CLIPTextConfig(
        bos_token_id=vocab["<|startoftext|>"], eos_token_id=vocab["<|endoftext|>"], pad_token_id=vocab["<|endoftext|>"],
        hidden_size=32, intermediate_size=37, num_attention_heads=4, num_hidden_layers=2,
        vocab_size=len(vocab), max_position_embeddings=16, projection_dim=32, hidden_act="gelu",
    )
    unet = UNet2DConditionModel(
        block_out_channels=(4, 8), layers_per_block=1, sample_size=8, in_channels=4, out_channels=4,
        down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"), up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"),
        attention_head_dim=(2, 4), use_linear_projection=True, addition_embed_type="text_time",
        addition_time_embed_dim=8, transformer_layers_per_block=(1, 1),
        projection_class_embeddings_input_dim=80, cross_attention_dim=64, norm_num_groups=1,
    )
    vae = AutoencoderKL(
        block_out_channels=[8, 8], in_channels=3, out_channels=3, latent_channels=4, norm_num_groups=1,
        down_block_types=["DownEncoderBlock2D", "DownEncoderBlock2D"], up_block_types=["UpDecoderBlock2D", "UpDecoderBlock2D"],
    )
    scheduler = EulerDiscreteScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear", steps_offset=1)
    pipe = StableDiffusionXLPipeline(
        vae=vae, text_encoder=CLIPTextModel(text_cfg), text_encoder_2=CLIPTextModelWithProjection(text_cfg),
        tokenizer=tokenizer, tokenizer_2=tokenizer, unet=unet, scheduler=scheduler,
    )
    pipe.set_progress_bar_config(disable=True)
    return pipe


def test_sdxl_with_a_tiny_random_pipeline(sdxl_cfg, dinner, tmp_path):
    pytest.importorskip("diffusers", reason="diffusers is not installed (optional extra `models`)")
    pytest.importorskip("transformers", reason="transformers is not installed (optional extra `models`)")
    pipe = _tiny_sdxl_pipeline(tmp_path)
    pipe.save_pretrained(tmp_path / "tiny")
    cfg = {**sdxl_cfg, "local_path": str(tmp_path / "tiny"), "resolution": 32, "batch_size": 2,
           "num_inference_steps": 2, "device": "cpu"}
    vlm = make_vlm(cfg, dinner)  # loads from the folder, offline, through AutoPipelineForText2Image
    out = vlm.generate([DINNER_PROMPT, DINNER_PROMPT, DINNER_PROMPT], [1, 2, 1])
    assert [g.image.size for g in out] == [(32, 21)] * 3
    assert out[0].image.tobytes() == out[2].image.tobytes()  # same seed, other batch
    assert out[0].image.tobytes() != out[1].image.tobytes()


# --- the layout prior on hand-made cases ------------------------------------------------------


def test_relaxation_separates_boxes_and_keeps_anchors_and_stacks(dinner):
    from lvdiffusor.scene import Workspace, pairwise_overlap
    from lvdiffusor.vlm.layout_prior import relax_overlaps

    ws = Workspace(0.9, 0.6)
    # A fork overlapping the plate's right edge by 1 cm is pushed right; the plate hardly moves.
    sizes = np.array([[0.26, 0.26], [0.03, 0.18]])
    xy = relax_overlaps(np.array([[0.0, 0.0], [0.135, 0.0]]), sizes, ["plate", "fork"], ws, {})
    assert pairwise_overlap(xy, sizes).max() == 0.0
    assert abs(xy[0, 0]) < 0.002 and xy[1, 0] > 0.145
    # A cup on its saucer is an intended stack: left where it is.
    sizes = np.array([[0.14, 0.14], [0.11, 0.08]])
    start = np.array([[0.2, 0.1], [0.2, 0.1]])
    assert np.allclose(relax_overlaps(start, sizes, ["saucer", "cup"], ws, dinner.stacking), start)
    # Boxes pushed against the table's edge stay inside it.
    sizes = np.array([[0.2, 0.2], [0.2, 0.2]])
    xy = relax_overlaps(np.array([[0.34, 0.0], [0.35, 0.0]]), sizes, ["napkin", "napkin"], ws, {})
    assert np.all(np.abs(xy) + sizes / 2 <= ws.half_extent + 1e-9)
    assert pairwise_overlap(xy, sizes).max() < 1e-6


def test_free_spot_avoids_what_is_on_the_table():
    from lvdiffusor.scene import Workspace, free_spot

    ws = Workspace(0.9, 0.6)
    # The left two thirds are taken: the new 10 cm box must go to the right third.
    taken_xy, taken_wh = np.array([[-0.15, 0.0]]), np.array([[0.6, 0.6]])
    for seed in range(5):
        x, y = free_spot(np.array([0.1, 0.1]), taken_xy, taken_wh, ws, np.random.default_rng(seed), tries=64)
        assert x - 0.05 >= 0.15 - 1e-9 and abs(x) + 0.05 <= 0.45 and abs(y) + 0.05 <= 0.3


def test_left_handed_layout_is_the_mirror_of_the_right_handed_one(dinner, photos):
    from lvdiffusor.vlm.layout_prior import sample_sizes, tidy_layout

    cats = ["plate", "fork", "knife", "spoon", "glass", "napkin", "cup", "saucer"]
    for seed in range(20):
        sizes = sample_sizes(cats, dinner, np.random.default_rng(seed))
        right = tidy_layout(cats, sizes, photos["dinner"], dinner.ws, "right", np.random.default_rng(seed + 1))
        left = tidy_layout(cats, sizes, photos["dinner"], dinner.ws, "left", np.random.default_rng(seed + 1))
        assert np.allclose(left.xy, right.xy * [-1, 1]) and left.resting == right.resting
        x = dict(zip(cats, right.xy[:, 0]))
        # every photo mode: the napkin left of (or under) the fork, the knife right, the saucer beyond
        assert x["napkin"] < x["fork"] < x["plate"] < x["knife"] < x["saucer"], seed
        assert right.xy[cats.index("glass"), 1] > right.xy[cats.index("knife"), 1]
        cup, saucer = cats.index("cup"), cats.index("saucer")
        assert (cup, saucer) in right.resting


def test_make_vlm_takes_the_params_node(params, dinner):
    vlm = make_vlm(params.vlm, dinner)  # a DictConfig, as other stages pass it
    assert vlm.name == "procedural" and vlm.frame.size_px == (360, 240)


def test_contact_sheet_tiles_in_order(tmp_path):
    from lvdiffusor.jobs.imagine import contact_sheet

    colours = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (9, 9, 9)]
    files = []
    for k, c in enumerate(colours):
        Image.new("RGB", (10, 5), c).save(tmp_path / f"{k}.png")
        files.append(tmp_path / f"{k}.png")
    sheet = contact_sheet(files, columns=3, gap=4)
    assert sheet.size == (38, 14)
    assert [sheet.getpixel(p) for p in [(0, 0), (14, 0), (28, 0), (0, 9), (14, 9)]] == [*colours, (255, 255, 255)]


def _drawn_mask(objects, seed=0):
    """Returns the pixels an object changes: the photo with it against the same photo without it
    (the table, the light and the noise of a seed are drawn before any object)."""
    from lvdiffusor.names import DINNER
    from lvdiffusor.scene import Workspace

    frame = PixelFrame.for_image(Workspace(0.9, 0.6), 360)
    full = np.asarray(draw.render(objects, frame, DINNER, np.random.default_rng(seed), noise_sigma=0.0)).astype(int)
    empty = np.asarray(draw.render([], frame, DINNER, np.random.default_rng(seed), noise_sigma=0.0)).astype(int)
    return np.abs(full - empty).sum(axis=2) > 90, frame


@pytest.mark.parametrize("yaw", [0.0, 0.35, -1.0, math.pi / 2])
def test_a_turned_object_is_drawn_turned_about_its_centre(yaw):
    """The pixels of a knife drawn at a yaw have their long axis at yaw + pi/2 (its height axis)
    and their centre at its pose; at yaw 0 the knife stands along y as before."""
    mask, frame = _drawn_mask([SceneObject("knife", 0.022, 0.21, 0.1, -0.05, yaw=yaw)])
    v, u = np.nonzero(mask)
    x, y = zip(*(frame.to_metres(a + 0.5, b + 0.5) for a, b in zip(u, v)))
    pts = np.stack([np.array(x), np.array(y)], axis=1)
    evals, evecs = np.linalg.eigh(np.cov(pts.T))
    major = math.atan2(evecs[1, 1], evecs[0, 1])
    off = (major - (yaw + math.pi / 2)) % math.pi
    assert min(off, math.pi - off) < math.radians(3)
    # Its extent along and across its axis: the box it was drawn in, centred on its pose.
    along = np.array([math.cos(major), math.sin(major)])
    across = np.array([-along[1], along[0]])
    a, c = pts @ along, pts @ across
    centre = along * (a.min() + a.max()) / 2 + across * (c.min() + c.max()) / 2
    assert np.allclose(centre, [0.1, -0.05], atol=0.006)
    assert np.ptp(a) == pytest.approx(0.21, abs=0.012) and np.ptp(c) == pytest.approx(0.022, abs=0.008)


def test_a_glass_is_drawn_upright_whatever_its_yaw():
    upright, _ = _drawn_mask([SceneObject("glass", 0.08, 0.08, 0.0, 0.0)])
    turned, _ = _drawn_mask([SceneObject("glass", 0.08, 0.08, 0.0, 0.0, yaw=1.0)])
    assert np.array_equal(upright, turned) and upright.sum() > 100
