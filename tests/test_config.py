"""params.yaml is conf/ composed; domains validate; the smoke profile shrinks every size."""

from __future__ import annotations

import pytest

from lvdiffusor.config import compose, load_params, to_dict
from lvdiffusor.domains import DomainError, load_domain


def test_params_yaml_is_not_stale(root):
    committed = to_dict(load_params(root / "params.yaml"))
    composed = to_dict(compose(config_dir=root / "conf"))
    assert committed == composed, "params.yaml is stale: run `lvd params --write`"


PAPER_SIZES = {"dinner_vanilla": 969, "dinner_lefthanded": 132, "office_vanilla": 165, "office_lefthanded": 161}


def test_four_domains_at_the_chosen_sizes_and_the_papers_one_override_away(root, params, domains):
    assert list(params.domain_names) == list(params.domains)  # the defaults list is the one home
    sizes = {n: d.sizes.train for n, d in domains.items()}
    # 3x the paper's for the small domains (the data-scaling study), the paper's for dinner_vanilla
    assert sizes == {"dinner_vanilla": 969, "dinner_lefthanded": 396, "office_vanilla": 495, "office_lefthanded": 483}
    assert all(d.sizes.test == 30 for d in domains.values())
    paper = compose(["experiment=paper_sizes"], config_dir=root / "conf")
    assert {n: paper.domains[n].sizes.train for n in PAPER_SIZES} == PAPER_SIZES


def test_workspaces_and_vocabularies(domains):
    dinner = {"plate", "bowl", "fork", "knife", "spoon", "cup", "glass", "napkin", "saucer"}
    office = {"monitor", "keyboard", "mouse", "laptop", "mug", "notebook", "pen", "phone", "lamp", "book"}
    for name, d in domains.items():
        if d.scenario == "dinner":
            assert (d.workspace.width, d.workspace.height) == (0.9, 0.6)
            assert dinner <= set(d.categories)
        else:
            assert (d.workspace.width, d.workspace.height) == (1.4, 0.8)
            assert office <= set(d.categories)
        assert d.handedness == ("left" if "lefthanded" in name else "right")


def test_smoke_profile_shrinks_sizes(smoke_params, params):
    for name in params.domain_names:
        small = smoke_params.domains[name].sizes
        full = params.domains[name].sizes
        assert small.train < full.train and small.test < full.test
    assert smoke_params.train.steps < params.train.steps
    assert len(smoke_params.seeds) < len(params.seeds) and len(smoke_params.domain_names) < len(params.domain_names)


def test_invalid_domain_value_is_named(params):
    bad = to_dict(params)
    bad["domains"]["office_vanilla"]["vocabulary"]["mouse"]["width"] = [0.1, 0.05]
    with pytest.raises(DomainError, match=r"domains\.office_vanilla\.vocabulary\.mouse"):
        load_domain(bad, "office_vanilla")


def test_rule_outside_vocabulary_is_rejected(params):
    bad = to_dict(params)
    bad["domains"]["dinner_vanilla"]["rules"].append({"kind": "behind", "object": "teapot", "anchor": "plate"})
    with pytest.raises(DomainError, match="teapot"):
        load_domain(bad, "dinner_vanilla")


def test_the_ablations_have_the_first_ablation_seed_count_seeds():
    from lvdiffusor.config import ConfigError, variant_seeds

    params = {"seeds": [4, 2, 7], "ablation_seed_count": 2}
    assert variant_seeds(params, "full") == [4, 2, 7]
    assert variant_seeds(params, "no_llm") == variant_seeds(params, "no_vlm") == [4, 2]
    assert variant_seeds({"seeds": [4, 2, 7]}, "no_vlm") == [4, 2, 7]  # absent: all of them
    with pytest.raises(ConfigError, match=r"ablation_seed_count is 4, but seeds has only 3"):
        variant_seeds({"seeds": [4, 2, 7], "ablation_seed_count": 4}, "no_llm")
    with pytest.raises(ConfigError, match="ablation_seed_count"):
        variant_seeds({"seeds": [0], "ablation_seed_count": 0}, "no_llm")
    with pytest.raises(ConfigError, match="seeds is missing"):
        variant_seeds({"ablation_seed_count": 1}, "full")


def test_stage_params_are_the_declared_keys_or_all_outside_a_checkout(params, monkeypatch):
    from lvdiffusor import config

    got = config.stage_params(params, "train", "dinner_vanilla", drop=("seeds", "ablation_seed_count"))
    assert set(got) == {"model", "train", "domains"} and set(got["domains"]) == {"dinner_vanilla"}
    assert config.stage_params(params, "no_such_stage") == to_dict(params)
    monkeypatch.setattr(config, "CODE_DVC_YAML", config.CODE_DVC_YAML.parent / "no-dvc.yaml")
    assert config.stage_params(params, "train", "dinner_vanilla") == to_dict(params)


def test_params_read_with_omegaconfs_yaml_rules_on_the_c_parser(tmp_path):
    """load_params parses with libyaml, keeping OmegaConf's rules: its float forms, no timestamps,
    a duplicate key an error, and the result equal to OmegaConf.load's."""
    from omegaconf import OmegaConf

    from lvdiffusor.config import ConfigError, repo_root

    assert load_params() == OmegaConf.load(repo_root() / "params.yaml")
    f = tmp_path / "p.yaml"
    f.write_text("a: 1e-3\nb: 2001-01-01\nc: .5\nd: 1_000\n")
    assert to_dict(load_params(f)) == {"a": 0.001, "b": "2001-01-01", "c": 0.5, "d": 1000} == to_dict(OmegaConf.load(f))
    f.write_text("seed: 1\nseed: 2\n")
    with pytest.raises(ConfigError, match=r"p.yaml: not valid YAML: found duplicate key seed at line 2"):
        load_params(f)
    f.write_text("- 1\n")
    with pytest.raises(ConfigError, match="expected a mapping at the top level"):
        load_params(f)
