"""`lvd bench kde`: seconds per KDE density on the grid, windowed (the default) against scipy summing
every pair, medians of repeated rounds in one run, and the largest difference between the two.

The offsets are drawn like the evaluation's: a cluster of relative positions per category pair
(sizes as a test set's and as three seeds' pooled goals), a correlated cloud, a layout rule's
near-constant offsets, at each kernel std floor of the sensitivity table.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from lvdiffusor.bench.timer import median_seconds
from lvdiffusor.config import load_params
from lvdiffusor.domains import load_domain
from lvdiffusor.evaluation.aggregate import SENSITIVITY_MIN_STDS
from lvdiffusor.evaluation.metrics import _RegularisedKDE, _windowed_density, relative_grid


def _cases(rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {
        "cluster 300": rng.normal([0.2, 0.05], [0.03, 0.02], size=(300, 2)),
        "cluster 900": rng.normal([0.2, 0.05], [0.03, 0.02], size=(900, 2)),
        "correlated 900": rng.multivariate_normal([0.0, 0.0], [[1.0, 0.9], [0.9, 1.0]], size=900) * 0.04,
        "near-constant 900": rng.normal([0.18, 0.0], 0.002, size=(900, 2)),
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lvd bench kde", description=__doc__)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--grid-size", type=int, default=128)
    parser.add_argument("--domain", default="dinner_vanilla", help="whose workspace spans the grid")
    args = parser.parse_args(argv)
    g = args.grid_size
    grid = relative_grid(load_domain(load_params(), args.domain), g)
    print(f"KDE on a {g}x{g} grid, median of {args.rounds} rounds each")
    for min_std in SENSITIVITY_MIN_STDS:
        for name, offsets in _cases(np.random.default_rng(0)).items():
            kde = _RegularisedKDE(offsets.T, "scott", min_std)
            windowed = _windowed_density(kde, grid)
            every = median_seconds(lambda: kde(grid), args.rounds)
            if windowed is None:
                print(f"min_std {min_std:.3f} {name:18s} every pair {every * 1e3:7.1f} ms; windows not used")
                continue
            ref = kde(grid)
            fast = median_seconds(lambda: _windowed_density(kde, grid), args.rounds)
            diff = float(np.max(np.abs(windowed - ref)) / ref.max())
            print(f"min_std {min_std:.3f} {name:18s} every pair {every * 1e3:7.1f} ms, windows {fast * 1e3:6.1f} ms: "
                  f"{every / fast:5.1f}x, largest difference {diff:.1e} of the peak")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
