"""The paper's arrangement metrics (Experiments, Appendix A) and the checks we add to them.

- Coverage score: the minimal matching distance between a ground-truth layout and the K goals
  generated for its configuration, min_k sum_objects ||p_gt - p_gen||^2 (metres squared).
  Objects of one category may swap, so they are matched within the category by the Hungarian
  algorithm before the distance is taken.
- Marginal KL: a 2D Gaussian KDE of the relative position of one category to another (e.g.
  Plate2Fork), KL(test || generated) evaluated on a grid of relative offsets.
- Functional accuracy, collision rate, out-of-workspace rate: fractions of generated layouts,
  through lvdiffusor.functional so that "functional" means one thing in the whole project.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Iterable, Iterator, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import gaussian_kde

from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.functional import has_collision, is_functional, out_of_workspace
from lvdiffusor.scene import Scene, SceneObject


class MetricError(LvdError, ValueError):
    """Generated goals do not fit the test configuration they were generated for."""


def matching_distance(gt: Scene, xy: np.ndarray) -> float:
    """Returns sum ||p_gt - p_gen||^2 over objects, same-category objects matched optimally.

    `xy` (N x 2) holds the generated centres in the order of `gt.objects`; within a category
    the assignment that minimises the summed squared distance is used.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.shape != (len(gt), 2):
        raise MetricError(f"scene {gt.id}: goals have shape {xy.shape}, expected ({len(gt)}, 2)")
    return float(matching_distances(gt, xy[None])[0])


def matching_distances(gt: Scene, samples: np.ndarray) -> np.ndarray:
    """Returns the (K,) matching distances (matching_distance) of K x N x 2 samples to `gt`: the
    categories that hold one object (most) for all K samples at once, only those with several
    matched by the Hungarian algorithm, sample by sample; the per-category costs are summed in
    the categories' order."""
    samples = np.asarray(samples, dtype=np.float64)
    if samples.ndim != 3 or samples.shape[0] == 0:
        raise MetricError(f"scene {gt.id}: expected K x {len(gt)} x 2 goals, got {samples.shape}")
    if samples.shape[1:] != (len(gt), 2):
        raise MetricError(f"scene {gt.id}: goals have shape {samples.shape[1:]}, expected ({len(gt)}, 2)")
    truth = gt.positions()
    totals = np.zeros(len(samples))
    for category in dict.fromkeys(gt.categories):
        idx = gt.of_category(category)
        if len(idx) == 1:
            totals += np.sum((truth[idx[0]] - samples[:, idx[0], :]) ** 2, axis=-1)
            continue
        for k, xy in enumerate(samples):
            diff = truth[idx][:, None, :] - xy[idx][None, :, :]
            cost = np.sum(diff**2, axis=-1)
            rows, cols = linear_sum_assignment(cost)
            totals[k] += float(cost[rows, cols].sum())
    return totals


def coverage_score(gt: Scene, samples: np.ndarray) -> float:
    """Returns CS_i = min over the K samples (K x N x 2) of the matching distance to `gt`."""
    return float(matching_distances(gt, samples).min())


def mean_goal_distance(gt: Scene, samples: np.ndarray) -> float:
    """Returns the mean over the K samples of the matching distance to `gt`: a single goal's error.

    The coverage score forgives a method whose goals are right only now and then (the min over
    K picks the lucky one); this is the number a robot executing one goal would meet.
    """
    return float(np.mean(matching_distances(gt, samples)))


def goal_scores(gt: Scene, samples: np.ndarray) -> tuple[float, float]:
    """Returns (coverage_score, mean_goal_distance) of the samples, from one pass over them."""
    d = matching_distances(gt, samples)
    return float(d.min()), float(np.mean(d))


def goal_scenes(gt: Scene, samples: np.ndarray) -> list[Scene]:
    """Returns the K generated layouts of `samples` (K x N x 3 poses: x, y, yaw) as scenes with the
    test objects' sizes, each object turned to its goal's yaw."""
    return [gt.with_poses(s) for s in np.asarray(samples, dtype=np.float64)]


def as_poses(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Returns (..., N, 3) poses of (..., N, 2) centres and (..., N) yaws."""
    xy = np.asarray(xy, dtype=np.float64)
    return np.concatenate([xy, np.broadcast_to(np.asarray(yaw, dtype=np.float64), xy.shape[:-1])[..., None]], axis=-1)


def functional_accuracy(layouts: Sequence[Scene], domain: Domain) -> float:
    """Returns the fraction of layouts that keep every applicable functional rule."""
    return _fraction(layouts, lambda s: is_functional(s, domain))


def collision_rate(layouts: Sequence[Scene], domain: Domain) -> float:
    """Returns the fraction of layouts with two overlapping boxes (stacking pairs allowed)."""
    return _fraction(layouts, lambda s: has_collision(s, domain))


def out_of_workspace_rate(layouts: Sequence[Scene], domain: Domain) -> float:
    """Returns the fraction of layouts with a box that leaves the workspace."""
    return _fraction(layouts, lambda s: out_of_workspace(s, domain))


def _fraction(layouts: Sequence[Scene], test) -> float:
    if not layouts:
        raise MetricError("no layouts to score")
    return sum(bool(test(s)) for s in layouts) / len(layouts)


def pair_name(anchor: str, other: str) -> str:
    """Returns the paper's name of a category pair, e.g. Plate2Fork."""
    return f"{anchor.capitalize()}2{other.capitalize()}"


def pair_instances(layouts: Iterable[Scene], anchor: str, other: str) -> Iterator[tuple[SceneObject, SceneObject]]:
    """Yields (anchor, other) of every layout holding both categories: every instance of `other`
    with the first instance of `anchor`, the same convention as lvdiffusor.functional.check_rules."""
    for scene in layouts:
        anchors = scene.of_category(anchor)
        if not anchors:
            continue
        a = scene.objects[anchors[0]]
        for i in scene.of_category(other):
            if i != anchors[0]:
                yield a, scene.objects[i]


def relative_positions(layouts: Iterable[Scene], anchor: str, other: str) -> np.ndarray:
    """Returns the M x 2 offsets p_other - p_anchor over every layout holding both categories
    (pair_instances)."""
    rows = [(o.x - a.x, o.y - a.y) for a, o in pair_instances(layouts, anchor, other)]
    return np.array(rows, dtype=np.float64).reshape(-1, 2)


@dataclass(frozen=True)
class KLConfig:
    """How the marginal KL is computed (params `eval.kl`, documented in conf/eval/default.yaml).

    grid_size: points per axis of the grid of relative offsets, which spans
    [-W, W] x [-H, H] for a W x H workspace (every possible offset), the same for every method.
    bandwidth: scipy gaussian_kde bw_method ('scott', 'silverman' or a factor).
    min_std: metres added in quadrature to each kernel's std, so that a set of offsets that is
    (nearly) constant, as a rule-based layout can be, still has a proper density.
    floor: probability added to every grid cell of both distributions before renormalising,
    so that KL stays finite where the generated density vanishes.
    yaw_bins, yaw_std_deg: the relative yaw's density (lvdiffusor.evaluation.orientation
    .relative_yaw_divergences): cells on the pair's circle, and the wrapped normal kernel's std.
    """

    grid_size: int = 128
    bandwidth: str | float = "scott"
    min_std: float = 0.005
    floor: float = 1e-6
    yaw_bins: int = 90
    yaw_std_deg: float = 5.0

    @classmethod
    def from_params(cls, kl: dict) -> "KLConfig":
        return cls(
            grid_size=int(kl["grid_size"]),
            bandwidth=kl["bandwidth"],
            min_std=float(kl["min_std"]),
            floor=float(kl["floor"]),
            yaw_bins=int(kl["yaw_bins"]),
            yaw_std_deg=float(kl["yaw_std_deg"]),
        )


class _RegularisedKDE(gaussian_kde):
    """scipy's gaussian_kde whose kernel covariance gets min_std^2 * I added.

    scipy factors the data covariance, which fails for offsets that lie on a line or a point;
    with the added term the kernel is always a proper 2D Gaussian.
    """

    def __init__(self, dataset: np.ndarray, bw_method, min_std: float):
        self._min_var = float(min_std) ** 2
        super().__init__(dataset, bw_method=bw_method)

    def _compute_covariance(self) -> None:
        self.factor = self.covariance_factor()
        data_cov = np.atleast_2d(np.cov(self.dataset, rowvar=True, bias=False, aweights=self.weights))
        self.covariance = data_cov * self.factor**2 + self._min_var * np.eye(self.d)
        self.cho_cov = np.linalg.cholesky(self.covariance).astype(np.float64)
        self.log_det = 2 * np.log(np.diag(self.cho_cov * np.sqrt(2 * np.pi))).sum()


def relative_grid(domain: Domain, grid_size: int) -> np.ndarray:
    """Returns the 2 x G^2 grid of relative offsets spanning [-W, W] x [-H, H]."""
    ws = domain.ws
    gx = np.linspace(-ws.width, ws.width, grid_size)
    gy = np.linspace(-ws.height, ws.height, grid_size)
    xx, yy = np.meshgrid(gx, gy, indexing="xy")
    return np.vstack([xx.ravel(), yy.ravel()])


def kde_on_grid(offsets: np.ndarray, grid: np.ndarray, cfg: KLConfig) -> np.ndarray | None:
    """Returns the KDE of `offsets` (M x 2) as probabilities over the grid cells (sums to 1), or
    None when the density underflows to 0 at every grid point (kernels far narrower than the
    grid's spacing, all between its points): then it has no value on this grid."""
    if len(offsets) < 3:
        raise MetricError(f"a 2D KDE needs at least 3 offsets, got {len(offsets)}")
    density = _grid_density(np.asarray(offsets, dtype=np.float64), np.asarray(grid, dtype=np.float64),
                            cfg.bandwidth, cfg.min_std)
    return None if density is None else _floored(density, cfg.floor)


_DENSITIES: OrderedDict[tuple, np.ndarray | None] = OrderedDict()
_DENSITIES_KEPT = 64  # 128 KiB each at the default 128 x 128 grid


def _grid_density(offsets: np.ndarray, grid: np.ndarray, bandwidth, min_std: float) -> np.ndarray | None:
    """Returns the KDE of `offsets` over `grid` normalised to sum 1 (None when it vanishes there).

    A stage scores the same offsets several times (the test set's against every method and seed,
    the pooled ones in the sensitivity table and again in the figures): each density is computed
    once and the last few are kept, keyed by the bytes of the inputs. The array is read-only.
    """
    key = (offsets.shape, offsets.tobytes(), grid.shape, hash(grid.tobytes()), str(bandwidth), float(min_std))
    if key in _DENSITIES:
        _DENSITIES.move_to_end(key)
        return _DENSITIES[key]
    kde = _RegularisedKDE(offsets.T, bandwidth, min_std)
    density = _windowed_density(kde, grid)
    if density is None:  # no regular grid, or kernels too narrow or too wide for windows to pay
        density = kde(grid)
    total = float(density.sum())
    out = None
    if np.isfinite(total) and total > 0:
        out = density / total
        out.setflags(write=False)
    _DENSITIES[key] = out
    if len(_DENSITIES) > _DENSITIES_KEPT:
        _DENSITIES.popitem(last=False)
    return out


_REACH = 10.0  # kernel stds of a window: a grid point outside it gets under exp(-50) of the kernel's peak
_NEAR_Q = 20.0  # the fallback: a kernel whose nearest grid point is this far (q = d' C^-1 d) or farther
_POINTS_PER_BLOCK = 256  # kernels summed at a time: a few MiB of temporaries


def _grid_axes(grid: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Returns the axes (gx, gy) of a grid made as relative_grid makes it, or None for any other grid."""
    if grid.ndim != 2 or grid.shape[0] != 2:
        return None
    g = int(round(np.sqrt(grid.shape[1])))
    if g < 2 or g * g != grid.shape[1]:
        return None
    gx, gy = grid[0, :g], grid[1, ::g]
    xx, yy = np.meshgrid(gx, gy, indexing="xy")
    if not (np.array_equal(xx.ravel(), grid[0]) and np.array_equal(yy.ravel(), grid[1])):
        return None
    return gx, gy


def _windowed_density(kde: gaussian_kde, grid: np.ndarray) -> np.ndarray | None:
    """Returns kde(grid), summing each kernel only over the grid points of its window, or None
    where that is not sure to give the same values (the caller then evaluates every pair).

    A kernel's window is the box of +-_REACH of its stds (and one cell) around its centre: a
    grid point outside it has q = d' C^-1 d > _REACH^2 (q is at least dx^2 / C_xx), so each
    term left out is below exp(-50) of the kernel's peak. None when a kernel's nearest grid point
    has q >= _NEAR_Q (kernels narrow against the grid's spacing, or beyond its edge), so every
    kernel keeps a term above exp(-10) on the grid and what is left out is below 1e-17 of the
    density's total; and None when
    the windows would cover a quarter of the grid or more (wide kernels), where they save little. scipy sums
    every (grid point, kernel) pair; the values agree to rounding (tests/test_metrics.py).
    """
    axes = _grid_axes(grid)
    if axes is None or kde.d != 2:
        return None
    gx, gy = axes
    dxs, dys = (gx[-1] - gx[0]) / (len(gx) - 1), (gy[-1] - gy[0]) / (len(gy) - 1)
    cov = kde.covariance
    hx = int(np.ceil(_REACH * np.sqrt(cov[0, 0]) / dxs)) + 1
    hy = int(np.ceil(_REACH * np.sqrt(cov[1, 1]) / dys)) + 1
    if (2 * hx + 1) * (2 * hy + 1) * 4 > len(gx) * len(gy):
        return None
    prec = np.linalg.inv(cov)
    # the axes padded by the half windows, with the grid's own values inside
    ex = np.concatenate([gx[0] - dxs * np.arange(hx, 0, -1), gx, gx[-1] + dxs * np.arange(1, hx + 1)])
    ey = np.concatenate([gy[0] - dys * np.arange(hy, 0, -1), gy, gy[-1] + dys * np.arange(1, hy + 1)])
    x, y = kde.dataset
    cx = np.clip(np.rint((x - gx[0]) / dxs).astype(np.int64), -hx, len(gx) - 1 + hx) + hx  # nearest column
    cy = np.clip(np.rint((y - gy[0]) / dys).astype(np.int64), -hy, len(gy) - 1 + hy) + hy
    acc = np.zeros(len(ey) * len(ex) + 1)
    wx, wy = np.arange(-hx, hx + 1), np.arange(-hy, hy + 1)
    for s in range(0, len(x), _POINTS_PER_BLOCK):
        cols = np.clip(cx[s:s + _POINTS_PER_BLOCK, None] + wx, 0, len(ex) - 1)
        rows = np.clip(cy[s:s + _POINTS_PER_BLOCK, None] + wy, 0, len(ey) - 1)
        dx = ex[cols] - x[s:s + _POINTS_PER_BLOCK, None]  # (b, wx)
        dy = ey[rows] - y[s:s + _POINTS_PER_BLOCK, None]  # (b, wy)
        q = (prec[0, 0] * dx * dx)[:, None, :] + (2.0 * prec[0, 1] * dx)[:, None, :] * dy[:, :, None] \
            + (prec[1, 1] * dy * dy)[:, :, None]
        # the nearest point of the grid itself (not of the padding): far for every kernel beyond
        # the grid's edge too, where its window's padding may be near
        on_x = (cols >= hx) & (cols < hx + len(gx))
        on_y = (rows >= hy) & (rows < hy + len(gy))
        nearest = np.where(on_y[:, :, None] & on_x[:, None, :], q, np.inf).min(axis=(1, 2))
        if float(nearest.max()) >= _NEAR_Q:
            return None
        flat = rows[:, :, None] * len(ex) + cols[:, None, :]
        # a clipped window repeats the edge: those cells go to the spare last slot, not the grid
        inside = ((cols == cx[s:s + _POINTS_PER_BLOCK, None] + wx)[:, None, :]
                  & (rows == cy[s:s + _POINTS_PER_BLOCK, None] + wy)[:, :, None])
        flat = np.where(inside, flat, len(acc) - 1)
        terms = np.exp(-0.5 * q) * kde.weights[s:s + _POINTS_PER_BLOCK, None, None]
        acc += np.bincount(flat.ravel(), weights=terms.ravel(), minlength=len(acc))
    inner = acc[:-1].reshape(len(ey), len(ex))[hy:hy + len(gy), hx:hx + len(gx)]
    # scipy's normalisation: (2 pi)^(-d/2) / sqrt(det C)
    return inner.ravel() / (2.0 * np.pi * np.sqrt(np.linalg.det(cov)))


def kl_divergence(p: np.ndarray, q: np.ndarray) -> float:
    """Returns sum_i p_i log(p_i / q_i) of two distributions over the same cells."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    mask = p > 0
    return float(np.sum(p[mask] * np.log(p[mask] / q[mask])))


def js_divergence(p: np.ndarray, q: np.ndarray) -> float:
    """Returns the Jensen-Shannon divergence (nats, in [0, log 2]) of two distributions over the same cells.

    Unlike KL(p || q) it is symmetric and bounded, and needs no floor where q vanishes: a method
    whose density misses the test's entirely scores log 2, not a number set by the floor.
    """
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    m = 0.5 * (p + q)

    def part(a: np.ndarray) -> float:
        # m can underflow to 0 where a is the smallest subnormal; such a cell adds nothing
        mask = (a > 0) & (m > 0)
        return float(np.sum(a[mask] * np.log(a[mask] / m[mask])))

    return 0.5 * part(p) + 0.5 * part(q)


def marginal_divergences(test_offsets: np.ndarray, gen_offsets: np.ndarray, domain: Domain,
                         cfg: KLConfig) -> dict[str, float | None]:
    """Returns {"kl": KL(test || generated), "js": JS(test, generated)} of two sets of relative
    offsets, each None when undefined.

    None means one set has fewer than 3 offsets (the category pair is too rare to estimate a
    2D density) or a density vanishes on the grid; the tables show it as n/a rather than a
    made-up number. JS is computed on the densities without the floor (it needs none), KL on
    the floored ones.
    """
    if len(test_offsets) < 3 or len(gen_offsets) < 3:
        return {"kl": None, "js": None}
    grid = relative_grid(domain, cfg.grid_size)
    raw = KLConfig(cfg.grid_size, cfg.bandwidth, cfg.min_std, 0.0)
    p, q = kde_on_grid(test_offsets, grid, raw), kde_on_grid(gen_offsets, grid, raw)
    if p is None or q is None:
        return {"kl": None, "js": None}
    return {"kl": kl_divergence(_floored(p, cfg.floor), _floored(q, cfg.floor)), "js": js_divergence(p, q)}


def _floored(p: np.ndarray, floor: float) -> np.ndarray:
    p = p + floor
    return p / p.sum()


def marginal_kl(test_offsets: np.ndarray, gen_offsets: np.ndarray, domain: Domain, cfg: KLConfig) -> float | None:
    """Returns KL(test || generated) of two sets of relative offsets, or None when undefined
    (fewer than 3 offsets in one set)."""
    return marginal_divergences(test_offsets, gen_offsets, domain, cfg)["kl"]


def summarise(values: Sequence[float]) -> dict[str, float]:
    """Returns {'mean', 'std'} of a list (population std, as the paper's error bars)."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        raise MetricError("no values to summarise")
    return {"mean": float(arr.mean()), "std": float(arr.std())}
