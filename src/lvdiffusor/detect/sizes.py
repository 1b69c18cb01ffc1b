"""How well a box's size fits each category's size range in the domain vocabulary."""

from __future__ import annotations

import numpy as np

from lvdiffusor.domains import Domain


def size_ranges(domain: Domain) -> np.ndarray:
    """Returns the (C, 2, 2) array [category, (width, height), (min, max)] in metres."""
    return np.array(
        [[spec.width, spec.height] for spec in domain.vocabulary.values()], dtype=np.float64
    )


def log_size_ranges(domain: Domain) -> tuple[np.ndarray, np.ndarray]:
    """Returns the (1, C, 2) logs of the ranges' minima and maxima, as size_misfit uses them
    (a caller that scores many boxes of one domain computes them once)."""
    ranges = size_ranges(domain)[None]  # (1, C, 2, 2)
    return np.log(ranges[..., 0]), np.log(ranges[..., 1])


def size_misfit(
    sizes: np.ndarray, domain: Domain, log_ranges: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """Returns the (N, C) misfit of N (width, height) boxes against each category's range.

    The misfit is the log-ratio by which the width and the height fall outside the range
    (0 inside it), summed over the two axes: a box twice too wide scores log 2. `log_ranges`
    is log_size_ranges(domain), when the caller has it already.
    """
    sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 1, 2)
    lo, hi = log_ranges if log_ranges is not None else log_size_ranges(domain)
    # np.maximum, not np.clip: the same values, at a fraction of the cost on the small arrays
    # the detector scores (hundreds of thousands of calls per data set).
    log_size = np.log(np.maximum(sizes, 1e-6))
    outside = np.maximum(lo - log_size, 0.0) + np.maximum(log_size - hi, 0.0)
    return outside.sum(axis=-1)
