"""Monte Carlo localisation (augmented MCL particle filter) on odometry and a 2D LiDAR.

The filter tracks the robot pose ``(x, y, yaw)`` in the map frame of a static
:class:`~eva_missions.gridmap.GridMap`:

* **Motion model** -- Thrun's odometry model: the odometry change between two filter
  steps is decomposed into a rotation, a translation and a rotation (``rot1``,
  ``trans``, ``rot2``), each perturbed with zero-mean Gaussian noise whose variance is
  set by ``alphas`` (Probabilistic Robotics, table 5.6). As in ROS AMCL, the motion is
  applied once per filter step to the odometry change *accumulated since the previous
  step*, so the injected noise does not depend on how often :meth:`update` is called.
* **Sensor model** -- a likelihood field: a beam end point at distance ``d`` from the
  nearest ``OCCUPIED`` cell has likelihood ``z_hit * exp(-d^2 / 2 sigma_hit^2) +
  z_rand / range_max``. ``d`` comes from a distance transform precomputed once.
  Beams without a return (``inf``/``nan``/``>= range_max``) or below ``range_min``
  carry no information and are skipped. Particles that are not on a ``FREE`` cell
  (inside a wall, in ``UNKNOWN`` space or off the map) get a likelihood of ~0.
  Beam skipping (as ROS AMCL's ``do_beamskip``): a beam whose end point is far from any
  wall for most of the belief probably hit something the map does not have (an
  obstacle at a checkpoint, a person) and is left out for every particle; without it a
  0.4 m box next to the route pulled the estimate 2-3 m away in tests. When nearly all
  beams would be skipped the filter is lost rather than occluded, and all are used.
* **De-skewing** -- a rotating LiDAR takes its beams one after another while the robot
  moves (the LDS-01 turns once in 0.2 s; at 1.5 rad/s the heading changes by 0.3 rad
  within one scan). Given :class:`ScanMotion` (each beam's time before the scan's
  stamp and the twist odometry measured meanwhile), every beam's end point is moved
  into the frame of the stamped pose before it is weighed, as motion-compensating
  LiDAR odometry does. Without it the scans of a robot turning in place fitted the
  map so badly that recovery injected random particles, and on a deck of look-alike
  aisles one of them took over 12 m from the robot.
* **Resampling** -- low-variance (systematic) resampling when the effective sample
  size drops below ``resample_neff_ratio * n_particles`` or when random particles are
  due to be injected. It is deferred to the start
  of the next sensor update, so that between updates the particle set carries the
  weights of the last scan and :meth:`estimate` is the weighted posterior mean.
* **Recovery** -- augmented MCL: short- and long-term averages (``w_fast``,
  ``w_slow``) of the measurement fit (the mean beam likelihood, about 0.95 when the
  scan matches the map) and, at each resampling, a fraction
  ``max(0, 1 - w_fast / w_slow, 1 - w_fast / fit_floor)`` of the particles is replaced
  by poses drawn uniformly over the free cells, so a kidnapped robot is found again.
  The ``fit_floor`` term is an addition to Thrun's rule: it keeps injecting while the
  fit stays poor, which a filter that locked onto a wrong place from the start (and
  so learnt a low ``w_slow``) would otherwise never do.

Poses are ``(x, y, yaw)`` tuples in metres and radians; yaw is wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from eva_missions.geometry import wrap_angle, wrap_angles
from eva_missions.gridmap import FREE, OCCUPIED, GridMap
from sim_backend.scan_motion import Frames, ScanMotion, to_stamp

Pose = tuple[float, float, float]

# Below this translation the direction of travel (rot1) is meaningless (AMCL uses the same).
_MIN_TRANS_FOR_HEADING = 0.01


@dataclass(frozen=True)
class MclParams:
    """Tuning of :class:`ParticleFilter`; the defaults were chosen by measurement on vg12.

    ``alphas`` are the odometry noise coefficients of Thrun's model, in this order:
    rotation noise from rotation, rotation noise from translation, translation noise
    from translation, translation noise from rotation (all variances per squared
    motion). ``beam_gain`` scales each beam's log-likelihood: 1 is the textbook
    product of independent beams, smaller values temper the over-confidence that
    comes from beams whose errors are in truth correlated (map errors, pose errors).
    """

    n_particles: int = 500
    alphas: tuple[float, float, float, float] = (0.02, 0.02, 0.02, 0.02)
    update_min_d: float = 0.05  # m of odometry travel that triggers a filter step
    update_min_a: float = 0.1  # rad of odometry rotation that triggers a filter step
    beams_used: int = 60  # valid beams used per scan, evenly spread over the valid ones
    sigma_hit: float = 0.1  # m, std of the likelihood-field Gaussian
    z_hit: float = 0.95
    z_rand: float = 0.05
    likelihood_max_dist: float = 1.0  # m, the distance field is clipped here
    field_upsample: int = 2  # distance field cells per map cell (sub-cell end-point accuracy)
    range_min: float = 0.12  # m, shorter readings are ignored
    beam_gain: float = 0.5
    outside_likelihood: float = 1e-9  # likelihood factor of a particle off the free space
    resample_interval: int = 1  # sensor updates between resampling decisions
    resample_neff_ratio: float = 0.5  # resample when N_eff < ratio * n_particles
    recovery_alpha_slow: float = 0.001
    recovery_alpha_fast: float = 0.1
    beam_skip_distance: float = 0.3  # m; an end point this near a wall "explains" a beam (0: off)
    beam_skip_threshold: float = 0.3  # skip beams explained for less of the belief than this
    beam_skip_max_fraction: float = 0.9  # skipping more than this many beams: use them all
    fit_floor: float = 0.75  # inject while the mean beam likelihood is below this (0: off)
    diverged_spread: float = 0.5  # m; spread above this means the filter is lost
    diverged_injection: float = 0.15  # injection probability above this also means lost
    # After an initialisation the fit test waits until the fit has reached fit_floor or
    # this many sensor updates have passed (two time constants of w_fast): a fresh
    # cloud fits worse than a converged one without being lost.
    fit_grace_updates: int = 20
    # Beams that went through a mapped wall, at the estimate: a short-term average share
    # above this also means lost (needs the map's ray caster; see ParticleFilter).
    diverged_see_through: float = 0.15
    see_through_margin: float = 0.3  # m, plus 5 % of the expected range, beyond the wall
    see_through_alpha: float = 0.3  # weight of each sensor update in that average
    laser_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # LiDAR pose in the robot frame

    def __post_init__(self) -> None:
        if min(self.n_particles, self.beams_used, self.resample_interval, self.field_upsample) < 1:
            raise ValueError(
                "n_particles, beams_used, resample_interval and field_upsample must be >= 1"
            )
        if len(self.alphas) != 4 or min(self.alphas) < 0:
            raise ValueError("alphas must be four non-negative numbers")
        if self.sigma_hit <= 0 or self.likelihood_max_dist <= 0:
            raise ValueError("sigma_hit and likelihood_max_dist must be > 0")
        if self.z_hit < 0 or self.z_rand < 0 or self.z_hit + self.z_rand <= 0:
            raise ValueError("z_hit and z_rand must be >= 0 and not both 0")
        if self.fit_grace_updates < 0:
            raise ValueError("fit_grace_updates must be >= 0")
        for name in ("fit_floor", "beam_skip_threshold", "beam_skip_max_fraction"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in [0, 1]")
        if not 0 <= self.recovery_alpha_slow <= self.recovery_alpha_fast <= 1:
            raise ValueError("need 0 <= recovery_alpha_slow <= recovery_alpha_fast <= 1")


def relative_pose(a: Pose, b: Pose) -> Pose:
    """Pose of ``b`` in the frame of ``a`` (``a^-1 * b``)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    c, s = math.cos(a[2]), math.sin(a[2])
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2]))


def odometry_deltas(a: Pose, b: Pose) -> tuple[float, float, float]:
    """Thrun's ``(rot1, trans, rot2)`` decomposition of the motion from pose ``a`` to ``b``."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    trans = math.hypot(dx, dy)
    if trans < _MIN_TRANS_FOR_HEADING:  # turning on the spot: all rotation in rot2
        rot1 = 0.0
    else:
        rot1 = wrap_angle(math.atan2(dy, dx) - a[2])
    return rot1, trans, wrap_angle(b[2] - a[2] - rot1)


def compose_pose(a: Pose, d: Pose) -> Pose:
    """Pose ``a * d``: the relative motion ``d`` applied in the frame of ``a``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * d[0] - s * d[1], a[1] + s * d[0] + c * d[1], wrap_angle(a[2] + d[2]))


class MapCaster(Protocol):
    """Distances to the first solid cell of the map along rays (``lidar.GridCaster``),
    from one origin or one per ray (a de-skewed scan's)."""

    def cast(
        self,
        ox: np.ndarray | float,
        oy: np.ndarray | float,
        angles: np.ndarray | None,
        max_range: float,
    ) -> tuple[np.ndarray, np.ndarray]: ...


class ParticleFilter:
    """Augmented Monte Carlo localisation against a static grid map.

    A new filter starts with particles spread uniformly over the free space (as after
    :meth:`initialise_global`); call :meth:`initialise` when the pose is known.
    Deterministic for a given ``rng`` seed.
    """

    def __init__(
        self,
        static: GridMap,
        params: MclParams | None = None,
        rng: np.random.Generator | None = None,
        caster: MapCaster | None = None,
    ) -> None:
        """``caster`` ray-casts ``static`` (the LiDAR simulator's map caster serves): with
        it, beams that went through a mapped wall at the estimate count as a sign of
        being lost (see :attr:`diverged`)."""
        self.map = static
        self._caster = caster
        self.params = params or MclParams()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._field = _Field(static, self.params.field_upsample, self.params.likelihood_max_dist)
        # Padded by one cell so that clipped out-of-map indices land on "off the map".
        self._free_padded = np.pad(static.grid == FREE, 1, constant_values=False)
        self._free_cells = np.flatnonzero(static.grid == FREE)
        if self._free_cells.size == 0:
            raise ValueError("the map has no FREE cell to localise in")
        self._tables: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        n = self.params.n_particles
        self._particles = np.zeros((n, 3))
        self._weights = np.full(n, 1.0 / n)
        self.initialise_global()

    # ----------------------------------------------------------------- state access
    @property
    def particles(self) -> np.ndarray:
        """Read-only ``(n, 3)`` array of particle poses ``x, y, yaw``."""
        view = self._particles.view()
        view.flags.writeable = False
        return view

    @property
    def weights(self) -> np.ndarray:
        """Read-only normalised particle weights (sum 1)."""
        view = self._weights.view()
        view.flags.writeable = False
        return view

    @property
    def n_eff(self) -> float:
        """Effective sample size ``1 / sum(w^2)``: n for uniform weights, 1 when degenerate."""
        return float(1.0 / np.sum(self._weights**2))

    @property
    def fit(self) -> float:
        """Short-term average measurement fit ``w_fast`` (0..~0.95; 0 before any scan)."""
        return self._w_fast

    @property
    def injection_probability(self) -> float:
        """Fraction of particles that the next resampling replaces with random poses."""
        if self._w_slow <= 0.0:  # no scan yet
            return 0.0
        floor = self.params.fit_floor
        below_floor = 1.0 - self._w_fast / floor if floor > 0 else 0.0
        return max(0.0, 1.0 - self._w_fast / self._w_slow, below_floor)

    @property
    def diverged(self) -> bool:
        """True when the filter is lost.

        Lost means the belief is spread wider than ``params.diverged_spread``, or the scans
        stopped fitting the particles so that recovery replaces more than
        ``params.diverged_injection`` of them, or (with a map caster) more than
        ``params.diverged_see_through`` of the beams, on a short-term average, went
        through a mapped wall at the estimate. Right after a kidnap the old, tight cloud
        is confidently wrong. The fit of the beams the belief explains does not always
        collapse then, since beam skipping drops the beams that would show it; and the
        likelihood field, which ignores occlusion, finds a wall near many end points of a
        wrong pose. A beam through a wall is impossible when the pose is right, whatever
        unmapped objects stand in the room (they only shorten beams). The fit test
        counts once the filter has settled after an initialisation (the fit reached
        ``params.fit_floor``, or ``params.fit_grace_updates`` sensor updates passed): a
        fresh cloud explains the scans less well than a converged one, and flagged the
        first seconds of some routes as lost.
        """
        p = self.params
        settled = self._fit_settled or self._sensor_updates >= p.fit_grace_updates
        lost_fit = settled and self.injection_probability > p.diverged_injection
        seen_through = self._see_through > p.diverged_see_through
        return lost_fit or seen_through or self.spread() > p.diverged_spread

    # -------------------------------------------------------------- initialisation
    def initialise(self, pose: Pose, std: Pose = (0.05, 0.05, 0.05)) -> None:
        """Gaussian cloud around ``pose``: the pose at the next :meth:`update` call.

        The next update takes its odometry as the new reference (no motion applied) and
        runs a sensor update if it is given a scan.
        """
        n = self.params.n_particles
        cloud = self.rng.normal(np.asarray(pose, float), np.asarray(std, float), size=(n, 3))
        cloud[:, 2] = wrap_angles(cloud[:, 2])
        self._reset(cloud)

    def initialise_global(self) -> None:
        """Particles uniform over the FREE cells with uniform yaw (global localisation)."""
        self._reset(self._random_poses(self.params.n_particles))

    def _reset(self, particles: np.ndarray) -> None:
        n = self.params.n_particles
        self._particles = particles
        self._weights = np.full(n, 1.0 / n)
        self._stats: tuple[Pose, np.ndarray] | None = None  # cache of _weighted_stats
        self._odom_ref: Pose | None = None  # odometry at the last filter step
        self._odom_last: Pose | None = None  # odometry at the last update() call
        self._resample_pending = False
        self._n_inject = 0
        self._w_slow = 0.0
        self._w_fast = 0.0
        self._see_through = 0.0  # short-term share of beams through mapped walls
        self._sensor_updates = 0
        self._fit_settled = False  # the fit has reached fit_floor since this reset

    def _random_poses(self, n: int) -> np.ndarray:
        """``n`` poses uniform over the FREE cells (each cell equally likely, uniform in it)."""
        cells = self.rng.choice(self._free_cells, size=n)
        iy, ix = np.divmod(cells, self.map.width)
        offset = self.rng.random((n, 2))
        res = self.map.resolution
        x = self.map.origin[0] + (ix + offset[:, 0]) * res
        y = self.map.origin[1] + (iy + offset[:, 1]) * res
        yaw = self.rng.uniform(-np.pi, np.pi, n)
        return np.column_stack([x, y, yaw])

    # ---------------------------------------------------------------------- update
    def update(
        self,
        odom_pose: Pose | np.ndarray,
        ranges: np.ndarray | None,
        angle_min: float,
        angle_increment: float,
        range_max: float,
        motion: ScanMotion | None = None,
    ) -> bool:
        """Feed the current odometry pose and (optionally) a scan; True if a sensor update ran.

        A filter step runs when the odometry has moved ``update_min_d`` or turned
        ``update_min_a`` since the last step (or on the first call after an
        initialisation): the particles are moved by the accumulated odometry change
        and, when ``ranges`` has at least one valid beam, weighted by the scan. Beam
        ``i`` points at ``angle_min + i * angle_increment`` in the LiDAR frame, which
        sits at ``params.laser_pose`` in the robot frame. With ``motion`` the beams are
        de-skewed into the frame of the pose the scan is stamped at.
        """
        odom = (float(odom_pose[0]), float(odom_pose[1]), float(odom_pose[2]))
        self._odom_last = odom
        first = self._odom_ref is None
        if first:
            self._odom_ref = odom
        elif not self._moved_enough(odom):
            return False
        else:
            assert self._odom_ref is not None  # set on the first update
            self._apply_motion(self._odom_ref, odom)
            self._odom_ref = odom
        if ranges is None:
            return False
        beams = self._select_beams(np.asarray(ranges, float), angle_min, angle_increment, range_max)
        if beams is None:
            return False
        if self._resample_pending:
            self._resample()
        self._weigh(*beams, range_max, motion)
        return True

    def _moved_enough(self, odom: Pose) -> bool:
        assert self._odom_ref is not None  # set on the first update
        dx, dy, dyaw = relative_pose(self._odom_ref, odom)
        p = self.params
        return math.hypot(dx, dy) >= p.update_min_d or abs(dyaw) >= p.update_min_a

    def _apply_motion(self, odom_from: Pose, odom_to: Pose) -> None:
        """Sample Thrun's odometry motion model for every particle."""
        a1, a2, a3, a4 = self.params.alphas
        rot1, trans, rot2 = odometry_deltas(odom_from, odom_to)
        # Driving backwards is a rot1 of ~pi, not a large turn: size noise by the smaller one.
        r1 = min(abs(rot1), abs(wrap_angle(rot1 - math.pi)))
        r2 = min(abs(rot2), abs(wrap_angle(rot2 - math.pi)))
        std_rot1 = math.sqrt(a1 * r1**2 + a2 * trans**2)
        std_trans = math.sqrt(a3 * trans**2 + a4 * (r1**2 + r2**2))
        std_rot2 = math.sqrt(a1 * r2**2 + a2 * trans**2)
        n = self.params.n_particles
        p = self._particles
        heading = p[:, 2] + rot1 - self.rng.normal(0.0, std_rot1, n)
        trans_hat = trans - self.rng.normal(0.0, std_trans, n)
        p[:, 0] += trans_hat * np.cos(heading)
        p[:, 1] += trans_hat * np.sin(heading)
        p[:, 2] = wrap_angles(heading + rot2 - self.rng.normal(0.0, std_rot2, n))
        self._stats = None

    def _select_beams(
        self, ranges: np.ndarray, angle_min: float, angle_increment: float, range_max: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Up to ``beams_used`` valid beams, evenly spread, as (ranges, angles, indices);
        None if no beam is valid."""
        valid = np.isfinite(ranges) & (ranges >= self.params.range_min) & (ranges < range_max)
        index = np.flatnonzero(valid)
        if index.size == 0:
            return None
        if index.size > self.params.beams_used:
            pick = np.linspace(0, index.size - 1, self.params.beams_used).round().astype(int)
            index = index[pick]
        return ranges[index], angle_min + index * angle_increment, index

    def _weigh(
        self,
        ranges: np.ndarray,
        angles: np.ndarray,
        index: np.ndarray,
        range_max: float,
        motion: ScanMotion | None,
    ) -> None:
        """Likelihood-field weighting, the w_slow / w_fast averages and the resampling decision."""
        p = self.params
        log_table, table = self._tables_for(range_max)
        frames = motion.beam_frames(index) if motion is not None else None
        cells = self._field.flat_index(*self._endpoints(ranges, angles, frames))  # (n, beams)
        keep = self._consistent_beams(cells)
        log_lik = log_table[cells[:, keep]].sum(axis=1)
        x, y = self._particles[:, 0], self._particles[:, 1]
        outside = ~_lookup(self._free_padded, self.map, x, y)
        log_outside = math.log(p.outside_likelihood) * outside
        # Mean likelihood of the kept beams: how well the scan fits, independent of the
        # number of beams and (unlike the product) not swamped by a few bad beams.
        fit = table[cells[:, keep]].mean(axis=1) * np.where(outside, p.outside_likelihood, 1.0)
        w_avg = float(np.dot(self._weights, fit))
        self._update_recovery_averages(w_avg)

        # The floor keeps underflowed weights finite (they stay ~0 after normalising).
        log_w = np.log(np.maximum(self._weights, 1e-300)) + p.beam_gain * log_lik + log_outside
        w = np.exp(log_w - log_w.max())
        self._weights = w / w.sum()
        self._stats = None
        if self._caster is not None:
            share = self._see_through_share(ranges, angles, range_max, frames)
            self._see_through += p.see_through_alpha * (share - self._see_through)
        self._sensor_updates += 1
        if self._sensor_updates % p.resample_interval == 0:
            self._n_inject = int(self.rng.binomial(p.n_particles, self.injection_probability))
            neff_low = self.n_eff < p.resample_neff_ratio * p.n_particles
            self._resample_pending = neff_low or self._n_inject > 0

    def _see_through_share(
        self,
        ranges: np.ndarray,
        angles: np.ndarray,
        range_max: float,
        frames: Frames | None,
    ) -> float:
        """Share of the beams that reach farther than the map allows at the estimate."""
        assert self._caster is not None  # only called with one
        (x, y, yaw), _ = self._weighted_stats()
        lx, ly, lyaw = self.params.laser_pose
        bx: np.ndarray | float = lx
        by: np.ndarray | float = ly
        if frames is not None:  # each beam from where the robot was when it was taken
            bx, by = to_stamp(frames, lx, ly)
            angles = angles + frames[2]
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = x + c * bx - s * by, y + s * bx + c * by
        expected, _ = self._caster.cast(ox, oy, yaw + lyaw + angles, range_max)
        beyond = ranges > expected + self.params.see_through_margin + 0.05 * expected
        return float(np.mean(beyond & np.isfinite(expected)))

    def _consistent_beams(self, cells: np.ndarray) -> np.ndarray:
        """Beams that enough of the belief explains (AMCL's beam skipping)."""
        p = self.params
        keep = np.ones(cells.shape[1], bool)
        if p.beam_skip_distance <= 0:
            return keep
        near = self._field.distance.ravel()[cells] < p.beam_skip_distance
        support = self._weights @ near
        keep = support >= p.beam_skip_threshold
        if keep.sum() < (1.0 - p.beam_skip_max_fraction) * keep.size:
            keep[:] = True
        return keep

    def _update_recovery_averages(self, w_avg: float) -> None:
        p = self.params
        if self._w_slow <= 0.0:  # first measurement: start both averages at it
            self._w_slow = self._w_fast = w_avg
        else:
            self._w_slow += p.recovery_alpha_slow * (w_avg - self._w_slow)
            self._w_fast += p.recovery_alpha_fast * (w_avg - self._w_fast)
        if self._w_fast >= p.fit_floor:
            self._fit_settled = True

    def _endpoints(
        self,
        ranges: np.ndarray,
        angles: np.ndarray,
        frames: Frames | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(n, beams)`` map x and y of every beam end point of every particle; ``frames``
        (see :meth:`ScanMotion.beam_frames`) de-skews them."""
        # cos(yaw + a) by the sum formula: n + beams trig calls instead of n * beams.
        c, s = np.cos(self._particles[:, 2:3]), np.sin(self._particles[:, 2:3])
        lx, ly, lyaw = self.params.laser_pose
        bx, by = lx + ranges * np.cos(angles + lyaw), ly + ranges * np.sin(angles + lyaw)
        if frames is not None:  # from the robot frame of each beam to that of the stamp
            bx, by = to_stamp(frames, bx, by)
        ex = self._particles[:, 0:1] + c * bx - s * by
        ey = self._particles[:, 1:2] + s * bx + c * by
        return ex, ey

    def _tables_for(self, range_max: float) -> tuple[np.ndarray, np.ndarray]:
        """Flat per-cell beam (log-likelihood, likelihood) on the padded field, per range_max."""
        tables = self._tables.get(range_max)
        if tables is None:
            p = self.params
            hit = np.exp(-(self._field.distance**2) / (2.0 * p.sigma_hit**2))
            likelihood = (p.z_hit * hit + p.z_rand / range_max).ravel()
            tables = (np.log(likelihood), likelihood)
            self._tables[range_max] = tables
        return tables

    def _resample(self) -> None:
        """Low-variance resampling, with ``_n_inject`` particles replaced by random poses."""
        n = self.params.n_particles
        keep = n - self._n_inject
        step = 1.0 / keep if keep else 1.0
        positions = self.rng.uniform(0.0, step) + step * np.arange(keep)
        cumulative = np.cumsum(self._weights)
        cumulative[-1] = 1.0  # guard the last bin against rounding
        index = np.searchsorted(cumulative, positions, side="right")
        self._particles = np.concatenate(
            [self._particles[index], self._random_poses(self._n_inject)]
        )
        self._weights = np.full(n, 1.0 / n)
        self._stats = None
        self._resample_pending = False
        self._n_inject = 0

    # -------------------------------------------------------------------- estimate
    def estimate(self) -> tuple[Pose, np.ndarray]:
        """Weighted mean pose (circular mean for yaw) and its 3x3 covariance (x, y, yaw).

        The odometry change since the last filter step (below the update thresholds) is
        composed onto the mean, so the estimate does not lag the robot between steps.
        """
        mean, cov = self._weighted_stats()
        if self._odom_ref is not None and self._odom_last is not None:
            mean = compose_pose(mean, relative_pose(self._odom_ref, self._odom_last))
        return mean, cov

    def spread(self) -> float:
        """Square root of the largest eigenvalue of the xy covariance (m); large = lost."""
        if self._stats is None:
            self._stats = self._compute_stats()
        cov = self._stats[1]
        # The 2 x 2 symmetric case in closed form: asked at every step, and numpy's
        # eigvalsh costs ten times as much for it.
        a, b, c = float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])
        largest = 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)
        return math.sqrt(max(largest, 0.0))

    def _weighted_stats(self) -> tuple[Pose, np.ndarray]:
        """Weighted mean and covariance, cached until the particles or weights change
        (the simulator asks every 50 ms step, the filter only moves every few)."""
        if self._stats is None:
            self._stats = self._compute_stats()
        mean, cov = self._stats
        return mean, cov.copy()

    def _compute_stats(self) -> tuple[Pose, np.ndarray]:
        w, p = self._weights, self._particles
        mx, my = float(w @ p[:, 0]), float(w @ p[:, 1])
        myaw = math.atan2(float(w @ np.sin(p[:, 2])), float(w @ np.cos(p[:, 2])))
        dev = np.column_stack([p[:, 0] - mx, p[:, 1] - my, wrap_angles(p[:, 2] - myaw)])
        cov = (dev * w[:, None]).T @ dev
        return (mx, my, myaw), cov


class _Field:
    """Distance (m) from points to the nearest OCCUPIED cell, on a grid ``upsample`` times finer.

    The map is split into ``upsample x upsample`` sub-cells; the distance transform runs
    between sub-cell centres and half a sub-cell is taken off, which approximates the
    distance to the obstacle *boundary* (a beam ends on a wall's face, not its centre).
    Clipped at ``max_dist`` and padded by one sub-cell of ``max_dist`` for off-map points.
    """

    def __init__(self, static: GridMap, upsample: int, max_dist: float) -> None:
        self.resolution = static.resolution / upsample
        self.origin = static.origin
        fine = np.kron(static.grid == OCCUPIED, np.ones((upsample, upsample), bool))
        if fine.any():
            not_obstacle = np.where(fine, 0, 255).astype(np.uint8)
            pixels = cv2.distanceTransform(not_obstacle, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
            d = np.maximum(pixels.astype(np.float64) - 0.5, 0.0) * self.resolution
        else:  # no obstacle at all: every end point is "far"
            d = np.full(fine.shape, max_dist)
        self.distance = np.pad(np.minimum(d, max_dist), 1, constant_values=max_dist)

    def flat_index(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Indices into ``distance.ravel()`` of the sub-cells holding map points."""
        iy, ix = _padded_index(self.distance.shape, self.origin, self.resolution, x, y)
        return iy * self.distance.shape[1] + ix


def _lookup(padded: np.ndarray, static: GridMap, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Values of a one-cell-padded copy of a map-shaped grid at map points."""
    return padded[_padded_index(padded.shape, static.origin, static.resolution, x, y)]


def _padded_index(
    shape: tuple[int, ...], origin: tuple[float, float], res: float, x: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(iy, ix)`` in a one-cell-padded grid of map points; points off it hit the padding."""
    ix = np.floor((x - origin[0]) * (1.0 / res)).astype(np.intp) + 1
    iy = np.floor((y - origin[1]) * (1.0 / res)).astype(np.intp) + 1
    np.clip(ix, 0, shape[1] - 1, out=ix)
    np.clip(iy, 0, shape[0] - 1, out=iy)
    return iy, ix
