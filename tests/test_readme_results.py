"""The README's result blocks are what the committed reports/ say: each marked block
(`<!-- report:NAME -->`) equals the block the report stage renders from reports/domains/ now, so a
figure in the README can neither be typed by hand nor drift from the reports."""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from lvdiffusor.config import to_dict
from lvdiffusor.reporting.report import BLOCK, readme_blocks, results_and_claims

ROOT = Path(__file__).resolve().parents[1]


def test_every_readme_block_equals_what_the_reports_render():
    params = to_dict(OmegaConf.load(ROOT / "params.yaml"))
    folders = {d: ROOT / "reports" / "domains" / d for d in params["domain_names"]}
    missing = [d for d, f in folders.items() if not (f / "metrics.json").exists()]
    if missing:
        pytest.fail(f"reports/domains/{missing[0]}/metrics.json is not committed; run `dvc repro` and commit reports/")
    results, claims = results_and_claims(folders, params)
    expected = readme_blocks(results, claims)
    found = {m.group("name"): m.group("body") for m in BLOCK.finditer((ROOT / "README.md").read_text())}
    assert found, "README.md has no report blocks"
    for name, body in found.items():
        assert name in expected, f"README block {name!r} is not one the report writes"
        assert body.strip() == expected[name].strip(), f"README block {name!r} differs from reports/ (run `dvc repro`)"
