"""Adding a domain is one file: a narrower dinner table is one YAML in conf/domain/ and its entry
in conf/config.yaml's defaults list, and the whole smoke chain (report included) runs it with no
other edit (issue 10)."""

from __future__ import annotations

import json

import pytest
import yaml
from pipeline_repo import make_repo, run

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800)]  # a whole smoke chain: wide for a loaded machine

NARROW = """\
# A fifth domain on the dinner scenario: a narrower table for a right-handed user.
defaults:
  - /scenario/dinner@_here_
  - _self_

name: dinner_narrow
title: "DinnerTable (Narrow)"
handedness: right
workspace: {width: 0.8, height: 0.6}   # 0.1 m narrower; the few-shot examples of conf/llm/examples/ must still fit
prompt:
  functional_layout: right-handed layout
sizes: {train: 969, val: 60, test: 30, oversample: 2.2}
"""


def test_a_new_domain_is_one_yaml_and_one_list_entry(tmp_path):
    def add_domain(repo):
        (repo / "conf" / "domain" / "dinner_narrow.yaml").write_text(NARROW)
        config = repo / "conf" / "config.yaml"
        text = config.read_text()
        anchor = "  - domain@domains.office_lefthanded: office_lefthanded\n"
        assert anchor in text
        config.write_text(text.replace(anchor, anchor + "  - domain@domains.dinner_narrow: dinner_narrow\n"))

    # the smoke profile shrinks the domains it knows; the new one is shrunk the same way here
    small = [f"domains.dinner_narrow.sizes.{k}={v}" for k, v in (("train", 12), ("val", 4), ("test", 4))]
    repo = make_repo(tmp_path / "repo", ("profile=smoke", "domain_names=[dinner_narrow]", *small), before_params=add_domain)
    params = yaml.safe_load((repo / "params.yaml").read_text())
    assert params["domain_names"] == ["dinner_narrow"]
    assert params["domains"]["dinner_narrow"]["workspace"] == {"width": 0.8, "height": 0.6}
    run(["dvc", "repro"], repo, timeout=1500)
    metrics = json.loads((repo / "reports" / "domains" / "dinner_narrow" / "metrics.json").read_text())
    assert "ours" in metrics["test_sets"]["pipeline"]["methods"]
    assert "DinnerTable (Narrow)" in (repo / "reports" / "README.md").read_text()
    models = sorted(p.relative_to(repo / "models").as_posix() for p in (repo / "models").rglob("*.pt"))
    assert models == [f"dinner_narrow/{v}/seed0.pt" for v in ("full", "no_llm", "no_vlm")] + ["joint/all/seed0.pt"]
    assert "ours_joint" in metrics["test_sets"]["pipeline"]["methods"]  # the joint model of the one domain
    status = run(["dvc", "status"], repo).stdout
    assert "changed" not in status, status
