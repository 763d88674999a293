"""Kernel DM+V gas distribution map and gas source (leak) estimation.

Kernel DM+V (Lilienthal et al. 2009, "A statistical approach to gas distribution
modelling with mobile robots -- the Kernel DM+V algorithm") turns point readings of a
gas detector into three grids over a rectangle of the map:

* ``mean``: the predicted mean concentration per cell,
* ``variance``: the predicted variance of a reading in that cell (how much readings
  fluctuate there, not how well the mean is known),
* ``confidence``: in [0, 1], how much data supports the cell (0 = no readings near it,
  the cell shows the prior, i.e. the average of all readings).

Per cell centre ``x_k`` and reading ``i`` at ``x_i`` with value ``r_i``::

    w_ik  = exp(-|x_i - x_k|^2 / (2 sigma^2))        (0 beyond cutoff_sigmas * sigma)
    Omega = sum_i w_ik                                 (effective number of readings)
    alpha = 1 - exp(-(Omega / sigma_omega)^2)          (confidence)
    mean  = alpha * sum_i w_ik r_i / Omega + (1 - alpha) * r0
    var   = alpha * sum_i w_ik (r_i - mean(cell(i)))^2 / Omega + (1 - alpha) * v0

``r0`` is the mean of all readings, ``v0`` the mean squared residual of all readings
against the mean of their own cell. The kernel is left unnormalised so that ``Omega``
counts readings and ``sigma_omega`` is in "readings" whatever the kernel width.

Grids are indexed ``[iy, ix]`` with row 0 at the *bottom* (minimum y), as in
:class:`eva_missions.gridmap.GridMap`; cell ``(ix, iy)`` covers
``[xmin + ix*cell, xmin + (ix+1)*cell) x [ymin + iy*cell, ymin + (iy+1)*cell)``.

Source estimate: by default a least-squares fit of the cone model of the system brief
(``y = A * max(0, s - d) / s``) to the raw readings, kept only when it explains the
readings at least about as well as the kernel map does; otherwise the confidence-weighted
centroid of the highest cells of the mean map ("centroid"). "variance" takes the same
centroid over the variance map: in a turbulent plume readings fluctuate most near the
source, where the puffs are still small and concentrated, so the variance peak sits nearer
the source than the mean peak, which is carried downwind (Lilienthal et al. 2009). The
cone fit recovers a cone exactly (tests on the brief's model), but a real plume is not a
cone: on the simulator's filament plume (``benchmarks/gas.py``, docs/benchmarks.md) the
three estimates are reported side by side. No source is reported when the map shows no
gas above the noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

Bounds = tuple[float, float, float, float]

# Weights per accumulation chunk (readings x (columns*nx + ny)): ~ tens of MB at most.
_CHUNK_ELEMENTS = 2_000_000
# Smallest variance used when scoring held-out readings (avoids log(0)).
_MIN_VARIANCE = 1e-3
SOURCE_METHODS = ("auto", "cone", "centroid", "variance")


@dataclass
class GasMapParams:
    """Settings of a Kernel DM+V map.

    cell: grid cell size (m).
    kernel_width: Gaussian kernel standard deviation sigma (m); ``None`` chooses it by
        k-fold cross-validation over ``candidate_widths`` (lowest mean negative log
        predictive density of the held-out readings, the criterion of Lilienthal et al.).
    cutoff_sigmas: readings farther than this many sigmas from a cell do not count.
    sigma_omega: confidence scale in effective readings: a cell with ``Omega ==
        sigma_omega`` has confidence 1 - 1/e = 0.63.
    candidate_widths: kernel widths tried by the cross-validation (m).
    cv_folds: number of folds; readings are assigned to folds at random (seeded).
    seed: seed of the fold assignment, so the chosen width is reproducible.
    top_fraction: the centroid method uses cells whose mean is at least this fraction
        of the way from the prior mean to the maximum.
    position_std: standard deviation (m) of the reading positions, i.e. of the robot's
        localisation; added isotropically to the source covariance, because a pose
        offset moves the estimate with it. 0 leaves the purely statistical covariance.
    min_signal_sigmas: no source is reported unless the map's peak exceeds the mean of
        all readings by this many residual standard deviations (sqrt of v0).
    max_fit_ratio: the cone fit is rejected (the centroid is used) when its residual
        variance exceeds this multiple of v0, i.e. when the readings are not cone-shaped.
    """

    cell: float = 0.1
    kernel_width: float | None = None
    cutoff_sigmas: float = 3.0
    sigma_omega: float = 2.0
    candidate_widths: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    cv_folds: int = 5
    seed: int = 0
    top_fraction: float = 0.8
    position_std: float = 0.05
    min_signal_sigmas: float = 5.0
    max_fit_ratio: float = 2.0

    def __post_init__(self) -> None:
        if self.cell <= 0:
            raise ValueError(f"cell must be > 0, got {self.cell}")
        if self.kernel_width is not None and self.kernel_width <= 0:
            raise ValueError(f"kernel_width must be > 0, got {self.kernel_width}")
        if not self.candidate_widths or min(self.candidate_widths) <= 0:
            raise ValueError("candidate_widths must be a non-empty set of positive widths")
        if self.sigma_omega <= 0 or self.cutoff_sigmas <= 0:
            raise ValueError("sigma_omega and cutoff_sigmas must be > 0")
        if self.position_std < 0:
            raise ValueError(f"position_std must be >= 0, got {self.position_std}")
        if self.cv_folds < 2:
            raise ValueError(f"cv_folds must be >= 2, got {self.cv_folds}")


@dataclass
class SourceEstimate:
    """Estimated gas source position (map frame, m) with its 2x2 covariance (m^2).

    method: "cone" (model fit to the readings), "centroid" or "variance" (top cells of the
    mean or variance map). amplitude, spread: fitted cone parameters (NaN for the maps).
    """

    x: float
    y: float
    cov: np.ndarray
    method: str = "cone"
    amplitude: float = math.nan
    spread: float = math.nan

    def ellipse(self, sigmas: float = 2.0) -> tuple[float, float, float]:
        """Semi-axes (major, minor, m) and major-axis angle (deg, from +x, CCW) of the
        ``sigmas``-sigma uncertainty ellipse."""
        std_major, std_minor, angle = _principal_axes(self.cov)
        return sigmas * std_major, sigmas * std_minor, angle

    def to_record(self) -> dict[str, Any]:
        """JSON-friendly summary: position, covariance and 1-sigma principal axes."""
        std_major, std_minor, angle = _principal_axes(self.cov)
        return {
            "x": float(self.x),
            "y": float(self.y),
            "cov": [[float(v) for v in row] for row in np.asarray(self.cov)],
            "std_major": float(std_major),
            "std_minor": float(std_minor),
            "angle_deg": float(angle),
            "method": self.method,
        }


def _principal_axes(cov: np.ndarray) -> tuple[float, float, float]:
    """1-sigma semi-axes (major, minor) and the major axis angle in degrees."""
    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float))
    vals = np.clip(vals, 0.0, None)
    major = vecs[:, 1]
    angle = math.degrees(math.atan2(major[1], major[0]))
    # An axis has no direction: fold the angle into (-90, 90].
    if angle <= -90.0:
        angle += 180.0
    elif angle > 90.0:
        angle -= 180.0
    return math.sqrt(vals[1]), math.sqrt(vals[0]), angle


@dataclass
class GasMap:
    """A computed Kernel DM+V map (grids ``[iy, ix]``, row 0 = minimum y).

    readings_xy / readings: the accepted raw readings the map was made from (used by
    the cone fit). n_rejected: readings refused by bounds / finiteness checks.
    residual_variance: v0, the mean squared residual of the readings against the map
    (a model-free estimate of the reading noise, used to judge signal and fit).
    cv_scores: kernel width -> mean held-out NLPD when the width was cross-validated.
    params: the settings the map was made with (the source estimate uses them).
    """

    mean: np.ndarray
    variance: np.ndarray
    confidence: np.ndarray
    bounds: Bounds
    cell: float
    kernel_width: float
    n_readings: int
    n_rejected: int = 0
    residual_variance: float = 0.0
    readings_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    readings: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cv_scores: dict[float, float] = field(default_factory=dict)
    params: GasMapParams = field(default_factory=GasMapParams)

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell centre coordinates (X, Y), each shaped like ``mean``."""
        ny, nx = self.mean.shape
        xs = self.bounds[0] + (np.arange(nx) + 0.5) * self.cell
        ys = self.bounds[2] + (np.arange(ny) + 0.5) * self.cell
        return np.meshgrid(xs, ys)

    def value_at(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of the cells holding points (x, y) (clipped to the grid)."""
        ix, iy = _cell_index(np.asarray(x), np.asarray(y), self.bounds, self.cell, self.mean.shape)
        return self.mean[iy, ix], self.variance[iy, ix]

    def source_estimate(self, method: str = "auto") -> SourceEstimate | None:
        """Leak position with its covariance; ``None`` without readings or when the map
        shows no gas above the noise (see :meth:`has_signal`).

        method: "cone" fits the brief's cone model to the raw readings (None if the fit
        fails); "centroid" takes the confidence-weighted centroid of the highest cells of
        the mean map, "variance" that of the variance map; "auto" uses the cone fit when
        it passes its checks (see ``_cone_fit``), the centroid otherwise. The covariance
        includes ``position_std**2`` on the diagonal.
        """
        if method not in SOURCE_METHODS:
            raise ValueError(f"unknown source method {method!r}")
        if not self.has_signal():
            return None
        estimate: SourceEstimate | None = None
        if method in ("auto", "cone"):
            estimate = self._cone_fit()
            if estimate is None and method == "cone":
                return None
        if method == "variance":
            estimate = self._centroid(self.variance, "variance")
        elif method == "centroid" or estimate is None:
            estimate = self._centroid(self.mean, "centroid")
        estimate.cov = estimate.cov + np.eye(2) * self.params.position_std**2
        return estimate

    def has_signal(self) -> bool:
        """Whether the map's peak stands ``min_signal_sigmas`` noise standard deviations
        above the mean of all readings (otherwise there is no leak to place).

        The noise is the residual variance of the readings, or, where lower, the variance
        map's quietest tenth of the well-covered cells: in a turbulent plume the readings
        fluctuate far above the sensor's noise, which the clean-air cells still show."""
        if self.n_readings == 0:
            return False
        excess = float(self.mean.max()) - float(np.mean(self.readings))
        quiet = self.variance[self.confidence > 0.5]
        noise_var = self.residual_variance
        if quiet.size:
            noise_var = min(noise_var, float(np.percentile(quiet, 10)))
        return excess > self.params.min_signal_sigmas * math.sqrt(max(noise_var, 1e-12))

    def _centroid(self, grid: np.ndarray, method: str) -> SourceEstimate:
        """Centroid of the cells near ``grid``'s peak (the mean or the variance map);
        cov = their weighted spatial spread.

        The spread (plus the cell's own uniform-position variance) is a measure of
        where the source may be, not the standard error of the centroid.
        """
        if method == "centroid":  # above the mean of all readings
            base = float(np.mean(self.readings)) if self.readings.size else 0.0
        else:  # above the typical cell
            base = float(np.median(grid))
        peak = float(grid.max())
        level = base + self.params.top_fraction * (peak - base)
        weights = np.clip(grid - level, 0.0, None) * self.confidence
        if not np.any(weights > 0):
            weights = (grid >= peak).astype(float)
        gx, gy = self.cell_centres()
        pts = np.column_stack([gx[weights > 0], gy[weights > 0]])
        w = weights[weights > 0]
        centre = np.average(pts, axis=0, weights=w)
        spread = np.cov(pts.T, aweights=w, bias=True) if len(w) > 1 else np.zeros((2, 2))
        cov = np.atleast_2d(spread) + np.eye(2) * self.cell**2 / 12.0
        return SourceEstimate(float(centre[0]), float(centre[1]), cov, method=method)

    def _cone_fit(self) -> SourceEstimate | None:
        """Least-squares fit of ``A * max(0, s - d) / s`` (params x0, y0, A, s).

        Starts at the map's peak with a few spreads (the model is flat outside the cone,
        so a poor start can stall) and keeps the lowest cost. Covariance of (x0, y0) is
        ``(J^T J)^-1 * SSR / (n - 4)`` from the Jacobian at the solution. Returns None
        when the fit fails, its amplitude is not clearly above its residual noise, its
        centre is implausibly far outside the bounds, or its residual variance exceeds
        ``max_fit_ratio`` times the map's ``residual_variance`` (wrong model).
        """
        xy, vals = self.readings_xy, self.readings
        if len(vals) < 8:
            return None
        iy, ix = np.unravel_index(int(np.argmax(self.mean)), self.mean.shape)
        gx, gy = self.cell_centres()
        amp0 = max(float(vals.max()), 1e-3)
        best = None
        from scipy.optimize import least_squares  # lazy: a slow import

        for s0 in (1.0, 2.0, 4.0):
            res = least_squares(
                _cone_residuals,
                x0=[gx[iy, ix], gy[iy, ix], amp0, s0],
                args=(xy, vals),
                bounds=([-np.inf, -np.inf, 0.0, self.cell], [np.inf, np.inf, np.inf, 50.0]),
                x_scale=[0.5, 0.5, amp0, 1.0],
            )
            if res.success and (best is None or res.cost < best.cost):
                best = res
        if best is None:
            return None
        dof = max(len(vals) - 4, 1)
        noise_var = 2.0 * best.cost / dof
        x0, y0, amp, spread = best.x
        # within 1 m of the surveyed box: a flat fit of a non-cone plume can put a huge cone's
        # centre tens of metres away, where nothing was measured
        near = _near_bounds(x0, y0, self.bounds, min(spread, 1.0))
        if amp < 5.0 * math.sqrt(noise_var) or not near:
            return None
        # Model check: the cone must explain the readings about as well as the model-free
        # kernel map does; a plume of another shape (wind) fits badly, and then the
        # Jacobian covariance would be far too small for the real error.
        if noise_var > self.params.max_fit_ratio * self.residual_variance:
            return None
        jtj = best.jac.T @ best.jac
        cov = np.linalg.pinv(jtj)[:2, :2] * noise_var
        if not np.all(np.isfinite(cov)):
            return None
        return SourceEstimate(float(x0), float(y0), cov, "cone", float(amp), float(spread))

    def to_record(self) -> dict[str, Any]:
        """JSON-friendly summary (no grids): bounds, cell, kernel width, counts, peak and
        the "auto" source estimate and the mean map's centroid (model-free; where a search
        for the source begins), each ``None`` without readings or without a signal."""
        source = self.source_estimate()
        centroid = self.source_estimate("centroid")
        return {
            "bounds": [float(b) for b in self.bounds],
            "cell": float(self.cell),
            "kernel_width": float(self.kernel_width),
            "n_readings": int(self.n_readings),
            "n_rejected": int(self.n_rejected),
            "max_mean": float(self.mean.max()) if self.mean.size else 0.0,
            "source": source.to_record() if source is not None else None,
            "centroid": centroid.to_record() if centroid is not None else None,
        }

    def heatmap_rgba(
        self, vmax: float | None = None, colormap: int = cv2.COLORMAP_JET
    ) -> np.ndarray:
        """RGBA uint8 image (ny, nx, 4) of the mean, row 0 = maximum y (image order).

        Colour: ``colormap`` over [0, vmax] (vmax defaults to the map maximum); alpha =
        255 * confidence, so cells without data are transparent over a map drawing.
        """
        top = float(self.mean.max()) if vmax is None else float(vmax)
        scaled = np.clip(self.mean / top, 0.0, 1.0) if top > 0 else np.zeros_like(self.mean)
        levels = np.round(scaled * 255.0).astype(np.uint8)
        rgb = cv2.cvtColor(cv2.applyColorMap(levels, colormap), cv2.COLOR_BGR2RGB)
        alpha = np.round(np.clip(self.confidence, 0.0, 1.0) * 255.0).astype(np.uint8)
        rgba: np.ndarray = np.flipud(np.dstack([rgb, alpha])).copy()
        return rgba


def _near_bounds(x: float, y: float, bounds: Bounds, margin: float) -> bool:
    """Whether (x, y) lies inside the bounds grown by ``margin`` (a plausible source)."""
    xmin, xmax, ymin, ymax = bounds
    return xmin - margin <= x <= xmax + margin and ymin - margin <= y <= ymax + margin


def _cone_residuals(p: np.ndarray, xy: np.ndarray, vals: np.ndarray) -> np.ndarray:
    """Model minus readings for the cone ``A * max(0, s - d) / s``."""
    d = np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1])
    residual: np.ndarray = p[2] * np.clip(p[3] - d, 0.0, None) / p[3] - vals
    return residual


def _cell_index(
    x: np.ndarray, y: np.ndarray, bounds: Bounds, cell: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Cell (ix, iy) of points, clipped so that points on the max edges land inside."""
    ix = np.clip(np.floor((x - bounds[0]) / cell).astype(int), 0, shape[1] - 1)
    iy = np.clip(np.floor((y - bounds[2]) / cell).astype(int), 0, shape[0] - 1)
    return ix, iy


class KernelDMV:
    """Accumulates gas readings inside ``bounds`` and computes a Kernel DM+V map.

    bounds: (xmin, xmax, ymin, ymax) in map metres. Readings outside the bounds (edges
    included) or with non-finite values are rejected and counted in ``n_rejected``.
    """

    def __init__(self, bounds: Bounds, params: GasMapParams | None = None) -> None:
        xmin, xmax, ymin, ymax = (float(b) for b in bounds)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"bounds must be (xmin, xmax, ymin, ymax) with min < max: {bounds}")
        self.bounds: Bounds = (xmin, xmax, ymin, ymax)
        self.params = params if params is not None else GasMapParams()
        cell = self.params.cell
        self.shape = (
            max(1, math.ceil((ymax - ymin) / cell - 1e-6)),
            max(1, math.ceil((xmax - xmin) / cell - 1e-6)),
        )
        self._xy: list[np.ndarray] = []
        self._values: list[np.ndarray] = []
        self.n_rejected = 0

    @property
    def n_readings(self) -> int:
        """Number of accepted readings."""
        return int(sum(len(v) for v in self._values))

    def add(self, x: float, y: float, value: float) -> None:
        """Add one reading at map position (x, y); rejected (counted) when invalid."""
        self.add_many(np.array([[x, y]], dtype=float), np.array([value], dtype=float))

    def add_many(self, xy: np.ndarray, values: np.ndarray) -> None:
        """Add readings ``xy`` (N, 2) with ``values`` (N,); invalid ones are counted."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        values = np.asarray(values, dtype=float).reshape(-1)
        if len(xy) != len(values):
            raise ValueError(f"{len(xy)} positions but {len(values)} values")
        xmin, xmax, ymin, ymax = self.bounds
        ok = (
            np.isfinite(xy).all(axis=1)
            & np.isfinite(values)
            & (xy[:, 0] >= xmin)
            & (xy[:, 0] <= xmax)
            & (xy[:, 1] >= ymin)
            & (xy[:, 1] <= ymax)
        )
        self.n_rejected += int(np.count_nonzero(~ok))
        if np.any(ok):
            self._xy.append(xy[ok])
            self._values.append(values[ok])

    def readings(self) -> tuple[np.ndarray, np.ndarray]:
        """All accepted readings as ((N, 2) positions, (N,) values)."""
        if not self._values:
            return np.zeros((0, 2)), np.zeros(0)
        return np.concatenate(self._xy), np.concatenate(self._values)

    def compute(self) -> GasMap:
        """Mean, variance and confidence grids; cross-validates the kernel width first
        when ``params.kernel_width`` is None. Without readings, all grids are zero."""
        xy, vals = self.readings()
        cv_scores: dict[float, float] = {}
        width = self.params.kernel_width
        if width is None:
            cv_scores = self.cross_validate(xy, vals)
            width = (
                min(cv_scores, key=cv_scores.__getitem__)
                if cv_scores
                else float(np.median(self.params.candidate_widths))
            )
        mean, var, conf, v0 = self._grids(xy, vals, width)
        return GasMap(
            mean=mean,
            variance=var,
            confidence=conf,
            bounds=self.bounds,
            cell=self.params.cell,
            kernel_width=float(width),
            n_readings=len(vals),
            n_rejected=self.n_rejected,
            residual_variance=v0,
            readings_xy=xy,
            readings=vals,
            cv_scores=cv_scores,
            params=self.params,
        )

    def cross_validate(self, xy: np.ndarray, vals: np.ndarray) -> dict[float, float]:
        """Mean held-out negative log predictive density per candidate width (lower is
        better). Folds are a seeded random partition of the readings; empty if there
        are fewer readings than folds."""
        k = self.params.cv_folds
        if len(vals) < k:
            return {}
        rng = np.random.default_rng(self.params.seed)
        fold = rng.permutation(len(vals)) % k
        scores: dict[float, float] = {}
        for width in self.params.candidate_widths:
            nlpd = np.empty(len(vals))
            for f in range(k):
                test = fold == f
                mean, var, _, _ = self._grids(xy[~test], vals[~test], width)
                ix, iy = _cell_index(
                    xy[test, 0], xy[test, 1], self.bounds, self.params.cell, self.shape
                )
                mu, v = mean[iy, ix], np.maximum(var[iy, ix], _MIN_VARIANCE)
                nlpd[test] = 0.5 * np.log(2.0 * np.pi * v) + (vals[test] - mu) ** 2 / (2.0 * v)
            scores[float(width)] = float(nlpd.mean())
        return scores

    def _grids(
        self, xy: np.ndarray, vals: np.ndarray, width: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The DM+V mean, variance and confidence grids for one kernel width, and v0."""
        if len(vals) == 0:
            zeros = np.zeros(self.shape)
            return zeros, zeros.copy(), zeros.copy(), 0.0
        omega, wsum = self._kernel_sums(xy, np.stack([np.ones_like(vals), vals]), width)
        alpha = 1.0 - np.exp(-((omega / self.params.sigma_omega) ** 2))
        r0 = float(vals.mean())
        local = np.divide(wsum, omega, out=np.full(self.shape, r0), where=omega > 0)
        mean = alpha * local + (1.0 - alpha) * r0
        ix, iy = _cell_index(xy[:, 0], xy[:, 1], self.bounds, self.params.cell, self.shape)
        sq_resid = (vals - mean[iy, ix]) ** 2
        v0 = float(sq_resid.mean())
        (vsum,) = self._kernel_sums(xy, sq_resid[None, :], width)
        local_var = np.divide(vsum, omega, out=np.full(self.shape, v0), where=omega > 0)
        variance = alpha * local_var + (1.0 - alpha) * v0
        return mean, variance, alpha, v0

    def _kernel_sums(self, xy: np.ndarray, columns: np.ndarray, width: float) -> np.ndarray:
        """Kernel-weighted sums ``sum_i w_ik c_i`` per cell for each row c of ``columns``
        (C, N); returns (C, ny, nx). A row of ones gives Omega.

        Exact in the reading positions (they are not snapped to cells). The Gaussian is
        separable, so the (cells x readings) weight matrix factors into per-axis weights
        and each sum is a matrix product ``Gy^T diag(c) Gx`` (all C in one product). The
        cutoff is applied per axis (a square of half-side ``cutoff_sigmas * sigma``) to
        keep that factorisation: cells in the square's corners, past the radial cutoff,
        get weights below exp(-cutoff_sigmas^2 / 2) (0.011 for 3 sigmas).
        """
        cell, (ny, nx) = self.params.cell, self.shape
        n_cols = len(columns)
        cutoff = self.params.cutoff_sigmas * width
        xs = self.bounds[0] + (np.arange(nx) + 0.5) * cell
        ys = self.bounds[2] + (np.arange(ny) + 0.5) * cell
        total = np.zeros((ny, n_cols * nx))
        step = max(1, _CHUNK_ELEMENTS // (n_cols * nx + ny))
        for start in range(0, len(xy), step):
            sl = slice(start, start + step)
            gx = _axis_weights(xs, xy[sl, 0], width, cutoff)
            gy = _axis_weights(ys, xy[sl, 1], width, cutoff)
            weighted = (columns[:, sl, None] * gx[None, :, :]).transpose(1, 0, 2)
            # einsum, not @: these products are small, and multithreaded BLAS ran them
            # 10x slower when another process held a core (measured on 2 cores).
            total += np.einsum("ni,nj->ij", gy, weighted.reshape(len(gx), n_cols * nx))
        grids: np.ndarray = total.reshape(ny, n_cols, nx).transpose(1, 0, 2)
        return grids


def _axis_weights(
    centres: np.ndarray, coords: np.ndarray, width: float, cutoff: float
) -> np.ndarray:
    """(readings, cells) 1-D Gaussian weights along one axis, zero beyond the cutoff."""
    d = coords[:, None] - centres[None, :]
    return np.where(np.abs(d) <= cutoff, np.exp(-(d**2) / (2.0 * width**2)), 0.0)
