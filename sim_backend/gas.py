"""Gas concentration field and mounted gas detectors (with injectable faults).

Two leak models, chosen per leak by the world file's ``gas_leaks[i].model``:

* ``cone`` (the system brief's sensor model, the default): a leak with spread ``s`` gives,
  at distance ``d`` from its centre, ``y = 100 (s - d) / s + v`` for ``d <= s`` and ``0``
  beyond, ``v`` Gaussian with standard deviation ``noise``; static, no time.
* ``filament``: a puff (filament) dispersion model after Farrell et al. (2002),
  "Filament-based atmospheric dispersion model to achieve short time-scale structure of
  odor plumes", as used by GADEN (Monroy et al. 2017). The source releases
  ``release_rate`` filaments per second; each is a Gaussian puff of ``q`` whose radius
  grows as ``r^2 = r0^2 + growth * age``. All move with the wind, whose direction
  meanders (an Ornstein-Uhlenbeck process of ``meander_deg`` standard deviation and
  ``meander_s`` time constant: the plume swings, so a fixed point sees gas come and go),
  plus a per-filament small-scale turbulent velocity (``turbulence`` m/s, 1 s time
  constant) that spreads them apart. The instantaneous concentration is the sum of the
  puffs (intermittent: mostly zero, with bursts), in the same units as the cone:
  ``strength`` is the mean concentration 1 m downwind of the source if the wind did not
  meander (the puffs' content follows from it, the wind speed and the release rate).
  Filaments are stepped every ``STEP_S`` of sim time; the plume is developed for
  ``warmup_s`` before t = 0. Walls are not modelled: filaments drift through them (the
  map is not known here).

Every sensor (the robot's detector, each mounted detector) has a first-order response
(``response_s`` rising, ``recovery_s`` falling, as metal-oxide sensors rise in seconds and
recover more slowly) applied between its readings, then the reading noise. Several leaks
add up; readings are clipped at 0. A cone leak keeps the brief's instantaneous,
noise-inside-the-spread reading unless ``response_s`` is set.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

FAULT_TYPES = ("stuck", "spike", "dropout")
GAS_MODELS = ("cone", "filament")
STEP_S = 0.1  # filament model time step (s of sim time)
REF_DISTANCE = 1.0  # m downwind where ``strength`` is the (unmeandering) mean concentration
MIN_WIND = 0.05  # m/s: below this, the puff content is set as if the wind were this
TURBULENCE_TAU_S = 1.0
# World-file keys of a leak beyond center/spread/noise; their defaults are the fields below.
PLUME_KEYS = (
    "model", "wind", "meander_deg", "meander_s", "turbulence", "release_rate", "r0", "growth",
    "strength", "max_age_s", "warmup_s", "response_s", "recovery_s",
)  # fmt: skip


@dataclass(frozen=True)
class GasLeak:
    """A leak at ``center`` (map metres) with reading ``noise`` (std) and its model.

    ``spread`` is the cone's radius (m). The filament model's parameters (defaults: a
    slow indoor air flow, 0.15 m/s along +x) are described in the module docstring.
    """

    center: tuple[float, float]
    spread: float = 2.0
    noise: float = 0.5
    model: str = "cone"
    wind: tuple[float, float] = (0.15, 0.0)  # m/s
    meander_deg: float = 25.0
    meander_s: float = 10.0
    turbulence: float = 0.05  # m/s
    release_rate: float = 10.0  # filaments per s
    r0: float = 0.05  # m
    growth: float = 0.002  # m^2/s
    strength: float = 50.0
    max_age_s: float = 60.0
    warmup_s: float = 60.0
    response_s: float | None = None  # cone: None keeps the brief's instantaneous reading
    recovery_s: float | None = None

    def __post_init__(self) -> None:
        try:
            cx, cy = (float(v) for v in self.center)
        except (TypeError, ValueError):
            raise ValueError(f"gas leak center must be two numbers, got {self.center!r}") from None
        if not (math.isfinite(cx) and math.isfinite(cy)):
            raise ValueError(f"gas leak center must be finite, got {self.center!r}")
        object.__setattr__(self, "center", (cx, cy))
        _check_number("gas leak spread", self.spread, minimum=0.0, strict=True)
        _check_number("gas leak noise", self.noise, minimum=0.0)
        if self.model not in GAS_MODELS:
            raise ValueError(
                f"gas leak model must be one of {list(GAS_MODELS)}, got {self.model!r}"
            )
        try:
            wx, wy = (float(v) for v in self.wind)
        except (TypeError, ValueError):
            raise ValueError(
                f"gas leak wind must be two numbers (m/s), got {self.wind!r}"
            ) from None
        _check_number("gas leak wind speed", math.hypot(wx, wy), minimum=0.0)
        object.__setattr__(self, "wind", (wx, wy))
        for name in ("meander_deg", "turbulence"):
            _check_number(f"gas leak {name}", getattr(self, name), minimum=0.0)
        for name in ("meander_s", "release_rate", "r0", "growth", "strength", "max_age_s"):
            _check_number(f"gas leak {name}", getattr(self, name), minimum=0.0, strict=True)
        _check_number("gas leak warmup_s", self.warmup_s, minimum=0.0)
        for name in ("response_s", "recovery_s"):
            if getattr(self, name) is not None:
                _check_number(f"gas leak {name}", getattr(self, name), minimum=0.0)

    @classmethod
    def from_mapping(cls, data: Mapping[str, object]) -> GasLeak:
        """Build from a world file's entry; a bad key or value raises a one-line ValueError."""
        unknown = sorted(
            str(k) for k in data if k not in ("center", "spread", "noise", *PLUME_KEYS)
        )
        if unknown:
            allowed = ["center", "spread", "noise", *PLUME_KEYS]
            raise ValueError(f"unknown key(s) {unknown}; allowed: {allowed}")
        kwargs: dict[str, Any] = dict(data)
        if "wind" in kwargs and not isinstance(kwargs["wind"], (list, tuple)):
            raise ValueError(f"wind must be [vx, vy] in m/s, got {kwargs['wind']!r}")
        for key, value in kwargs.items():
            if key not in ("center", "model", "wind") and value is not None:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"{key} must be a number, got {value!r}")
        return cls(**kwargs)

    @property
    def time_constants(self) -> tuple[float, float]:
        """(rise, recovery) of a sensor in this leak's gas, s; 0 is instantaneous."""
        default = 2.0 if self.model == "filament" else 0.0
        rise = default if self.response_s is None else self.response_s
        decay = 4.0 * rise if self.recovery_s is None else self.recovery_s
        return rise, decay

    @property
    def q(self) -> float:
        """Puff content: a train of puffs ``U / release_rate`` apart along a straight line
        averages ``rate / U * q / (2 pi r^2)`` on it; that is ``strength`` at REF_DISTANCE."""
        speed = max(math.hypot(*self.wind), MIN_WIND)
        r2 = self.r0**2 + self.growth * REF_DISTANCE / speed
        return self.strength * 2 * math.pi * r2 * speed / self.release_rate

    def mean(self, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """The cone, noise-free, at map points (vectorised): 100 (s - d) / s, 0 beyond s."""
        d = np.hypot(
            np.asarray(x, dtype=float) - self.center[0], np.asarray(y, dtype=float) - self.center[1]
        )
        return np.where(d <= self.spread, 100.0 * (self.spread - d) / self.spread, 0.0)


class FilamentPlume:
    """The filaments of one leak, stepped in sim time (see the module docstring)."""

    def __init__(self, leak: GasLeak, rng: np.random.Generator) -> None:
        self.leak = leak
        self.rng = rng
        self.t = -leak.warmup_s
        self.pos = np.zeros((0, 2))
        self.vel = np.zeros((0, 2))  # small-scale turbulent velocity of each filament
        self.r2 = np.zeros(0)
        self.age = np.zeros(0)
        self.phase = 0.0  # wind direction offset (rad), the meander
        self._due = 0.0  # filaments owed to the release rate

    def advance_to(self, t: float) -> None:
        """Step until the plume's time is within one step of ``t`` (never backwards)."""
        while self.t + STEP_S <= t + 1e-9:
            self._step(STEP_S)

    def _step(self, dt: float) -> None:
        leak, rng = self.leak, self.rng
        tau = leak.meander_s
        sigma = math.radians(leak.meander_deg)
        self.phase += -self.phase / tau * dt + sigma * math.sqrt(2 * dt / tau) * rng.normal()
        speed = math.hypot(*leak.wind)
        heading = math.atan2(leak.wind[1], leak.wind[0]) + self.phase
        wind = np.array([speed * math.cos(heading), speed * math.sin(heading)])
        self._due += leak.release_rate * dt
        new = int(self._due)
        self._due -= new
        if new:
            self.pos = np.vstack([self.pos, np.tile(leak.center, (new, 1))])
            self.vel = np.vstack([self.vel, np.zeros((new, 2))])
            self.r2 = np.concatenate([self.r2, np.full(new, leak.r0**2)])
            self.age = np.concatenate([self.age, np.zeros(new)])
        a = dt / TURBULENCE_TAU_S
        noise = rng.normal(size=self.vel.shape)
        self.vel += -self.vel * a + leak.turbulence * math.sqrt(2 * a) * noise
        self.pos += (wind + self.vel) * dt
        self.r2 += leak.growth * dt
        self.age += dt
        self.t += dt
        keep = self.age < leak.max_age_s
        if not keep.all():
            self.pos, self.vel, self.r2, self.age = (
                self.pos[keep],
                self.vel[keep],
                self.r2[keep],
                self.age[keep],
            )

    def concentration(self, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """Instantaneous concentration at map points (the sum of the Gaussian puffs)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        shape = np.broadcast(x, y).shape
        if not len(self.r2):
            return np.zeros(shape)
        px, py = x.reshape(-1, 1), y.reshape(-1, 1)
        d2 = (px - self.pos[:, 0]) ** 2 + (py - self.pos[:, 1]) ** 2
        peak = self.leak.q / ((2 * math.pi) ** 1.5 * self.r2**1.5)
        return (peak * np.exp(-d2 / (2 * self.r2))).sum(axis=1).reshape(shape)

    def visible_puffs(self, min_path: float) -> np.ndarray:
        """``(N, 3)``: x, y and visible radius of each filament, where a line of sight
        through it integrates to at least ``min_path`` (concentration x metres, the IR
        camera's detection limit). Through a Gaussian puff at offset ``b`` the integral is
        ``q / (2 pi r^2) exp(-b^2 / (2 r^2))``."""
        column = self.leak.q / (2 * math.pi * self.r2)
        seen = column > min_path
        radius = np.sqrt(self.r2[seen] * 2 * np.log(column[seen] / min_path))
        return np.column_stack([self.pos[seen], radius])


class _Response:
    """A sensor's first-order response, updated at each reading (sample and hold)."""

    def __init__(self) -> None:
        self.value = 0.0
        self.t: float | None = None

    def update(self, concentration: float, t: float, rise: float, decay: float) -> float:
        tau = rise if concentration >= self.value else decay
        if self.t is None or tau <= 0:
            self.value = concentration if tau <= 0 else 0.0
        else:
            alpha = 1.0 - math.exp(-max(t - self.t, 0.0) / tau)
            self.value += alpha * (concentration - self.value)
        self.t = t
        return self.value


class GasField:
    """The concentration field of a set of leaks; ``read`` draws one sensor reading."""

    def __init__(self, leaks: Sequence[GasLeak], rng: np.random.Generator | int | None = None):
        self.leaks = list(leaks)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.t = 0.0
        self.plumes: dict[int, FilamentPlume] = {}
        if any(leak.model == "filament" for leak in self.leaks):
            # its own stream, so that the plume does not shift the simulator's other draws
            # with every step (one draw here, and only when a filament leak exists)
            own = np.random.default_rng(int(self.rng.integers(2**63)))
            for i, leak in enumerate(self.leaks):
                if leak.model == "filament":
                    self.plumes[i] = FilamentPlume(leak, own)
        self._sensors: dict[tuple[str, int], _Response] = {}

    def advance_to(self, t: float) -> None:
        """Let the filament plumes evolve to sim time ``t``."""
        self.t = max(self.t, t)
        for plume in self.plumes.values():
            plume.advance_to(self.t)

    def leak_mean(self, index: int, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """Leak ``index``'s noise-free concentration now (the cone, or the puffs)."""
        plume = self.plumes.get(index)
        return plume.concentration(x, y) if plume is not None else self.leaks[index].mean(x, y)

    def mean(self, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """Noise-free concentration at map points now (vectorised; the ground truth)."""
        total = np.zeros(np.broadcast(np.asarray(x), np.asarray(y)).shape)
        for i in range(len(self.leaks)):
            total = total + self.leak_mean(i, x, y)
        return total

    def read(self, x: float, y: float, t: float | None = None, sensor: str = "robot") -> float:
        """One reading of ``sensor`` at ``(x, y)`` at sim time ``t`` (None: the field's time).

        Per leak: its concentration there, through the sensor's response to that gas,
        plus its Gaussian noise (a cone leak: only within its spread, as in the brief);
        the sum is clipped at 0.
        """
        if t is not None:
            self.advance_to(t)
        total = 0.0
        for i, leak in enumerate(self.leaks):
            rise, decay = leak.time_constants
            if leak.model == "cone" and rise == 0 and decay == 0:
                if math.hypot(x - leak.center[0], y - leak.center[1]) <= leak.spread:
                    total += float(leak.mean(x, y))
                    if leak.noise > 0:
                        total += float(self.rng.normal(0.0, leak.noise))
                continue
            level = float(self.leak_mean(i, np.array(x), np.array(y)))
            response = self._sensors.setdefault((sensor, i), _Response())
            total += response.update(level, self.t, rise, decay)
            if leak.noise > 0:
                total += float(self.rng.normal(0.0, leak.noise))
        return max(total, 0.0)

    def plume_spheres(self, min_path: float, radius: float, top: float) -> list[np.ndarray]:
        """What the IR camera sees, per leak: ``(N, 4)`` rows x, y, z centre and radius.

        A cone leak is one sphere of ``radius`` resting on the floor and reaching ``top``;
        a filament leak, each of its puffs as far as it exceeds ``min_path`` (centred at
        ``top - radius``, the cone's centre height, so both models look alike up close).
        """
        out = []
        for i, leak in enumerate(self.leaks):
            plume = self.plumes.get(i)
            if plume is None:
                out.append(np.array([[*leak.center, top - radius, radius]]))
                continue
            puffs = plume.visible_puffs(min_path)
            z = np.full((len(puffs), 1), top - radius)
            out.append(np.column_stack([puffs[:, :2], z, puffs[:, 2:]]))
        return out


@dataclass(frozen=True)
class Fault:
    """A detector fault active for ``at <= t < at + duration`` (seconds of sim time).

    ``stuck`` holds ``value`` (or, if ``value`` is None, the last good reading before the
    fault); ``spike`` reports ``value``; ``dropout`` publishes nothing. ``duration`` may
    be ``inf`` (never recovers). Bad parameters raise ``ValueError`` naming the field.
    """

    type: str
    at: float
    duration: float = math.inf
    value: float | None = None

    def __post_init__(self) -> None:
        validate_fault(self)

    def active(self, t: float) -> bool:
        return self.at <= t < self.at + self.duration

    @classmethod
    def from_mapping(cls, data: Mapping[str, object]) -> Fault:
        """Build from a mapping such as a world file's ``fault:`` entry."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a fault must be a mapping, got {type(data).__name__}")
        allowed = ("type", "at", "duration", "value")
        unknown = sorted(str(k) for k in data if k not in allowed)
        if unknown:
            raise ValueError(f"unknown fault field(s) {unknown}; allowed: {list(allowed)}")
        for key in ("type", "at"):
            if key not in data:
                raise ValueError(f"fault needs '{key}'")
        given: dict[str, Any] = dict(data)  # each field is checked by validate_fault
        return cls(**given)


def validate_fault(fault: Fault) -> None:
    """Raise ``ValueError`` with a clear message if the fault's parameters are unusable."""
    if fault.type not in FAULT_TYPES:
        raise ValueError(f"fault type must be one of {list(FAULT_TYPES)}, got {fault.type!r}")
    _check_number("fault at", fault.at, minimum=0.0)
    _check_number("fault duration", fault.duration, minimum=0.0, strict=True, allow_inf=True)
    if fault.value is not None:
        _check_number("fault value", fault.value, minimum=0.0)
    if fault.type == "spike" and fault.value is None:
        raise ValueError("a 'spike' fault needs a value (the reading it reports)")
    if fault.type == "dropout" and fault.value is not None:
        raise ValueError("a 'dropout' fault publishes nothing: it takes no value")


def _check_number(
    name: str, value: object, minimum: float, strict: bool = False, allow_inf: bool = False
) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if value < minimum or (strict and value == minimum):
        relation = ">" if strict else ">="
        raise ValueError(f"{name} must be {relation} {minimum:g}, got {value!r}")


@dataclass
class GasDetector:
    """A gas detector mounted at ``position`` (map metres), optionally with a fault."""

    id: str
    position: tuple[float, float]
    fault: Fault | None = None
    _last: float | None = field(default=None, init=False, repr=False)
    _held: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            px, py = (float(v) for v in self.position)
        except (TypeError, ValueError):
            raise ValueError(
                f"detector {self.id!r}: position must be two numbers, got {self.position!r}"
            ) from None
        self.position = (px, py)
        if self.fault is not None and not isinstance(self.fault, Fault):
            raise ValueError(f"detector {self.id!r}: fault must be a Fault, got {self.fault!r}")

    def read(self, gas_field: GasField, t: float) -> float | None:
        """The detector's reading at sim time ``t``; ``None`` means it publishes nothing.

        While its fault is active: ``dropout`` gives None, ``spike`` the fault's value,
        ``stuck`` the fault's value or else the last reading before the fault (the first
        reading of the fault if there was none before).
        """
        fault = self.fault
        if fault is not None and fault.active(t):
            if fault.type == "dropout":
                return None
            if fault.type == "spike":
                assert fault.value is not None  # validate_fault: a spike has its value
                return float(fault.value)
            if self._held is None:
                self._held = fault.value if fault.value is not None else self._last
                if self._held is None:
                    self._held = gas_field.read(*self.position, t, sensor=self.id)
            return float(self._held)
        self._held = None  # a later fault holds a fresh value
        self._last = gas_field.read(*self.position, t, sensor=self.id)
        return self._last
