"""The report's tables in GitHub Markdown (and their CSV twins): intervals, divergences per pair."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Mapping, Sequence

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.metrics import pair_name
from lvdiffusor.io import write_text
from lvdiffusor.names import label, method_order


def interval_text(m: Mapping | None, digits: int = 4) -> str:
    """Returns "mean ± ci95" of an aggregated score ("mean" alone with one seed, n/a when missing)."""
    if m is None:
        return "n/a"
    ci = m.get("ci95")
    return f"{m['mean']:.{digits}f}" + ("" if ci is None else f" ± {ci:.{digits}f}")
def divergence_rows(methods: Mapping[str, Mapping], pairs: Sequence[str], div: str = "kl") -> list[list[str]]:
    """Returns table rows [method, mean ± ci95 of `div` ("kl" or "js") per pair...]."""
    return [[label(key)] + [interval_text(methods[key].get(div, {}).get(p), 3) for p in pairs]
            for key in method_order(list(methods))]
def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Returns a GitHub Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"
def write_divergence_tables(methods: Mapping[str, Mapping], domain: Domain, folder: str | Path, prefix: str) -> list[Path]:
    """Returns the paths of `prefix`divergences.md and .csv: KL(test || method) and JS per pair."""
    import csv

    pairs = [pair_name(a, b) for a, b in domain.kl_pairs]
    folder = Path(folder)
    title = domain.title
    md = folder / f"{prefix}divergences.md"
    write_text(md, f"Marginal KL(test || generated) on {title} (lower is better; mean ± 95% interval over seeds)\n\n"
               + markdown_table(["Method"] + pairs, divergence_rows(methods, pairs, "kl"))
               + "\nJensen-Shannon divergence (nats, at most log 2 = 0.693)\n\n"
               + markdown_table(["Method"] + pairs, divergence_rows(methods, pairs, "js")))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["method", "divergence"] + pairs)
    for key in method_order(list(methods)):
        for div in ("kl", "js"):
            values = methods[key].get(div, {})
            writer.writerow([key, div] + ["" if values.get(p) is None else repr(values[p]["mean"]) for p in pairs])
    csv_path = folder / f"{prefix}divergences.csv"
    write_text(csv_path, buf.getvalue())
    return [md, csv_path]
