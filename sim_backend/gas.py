"""Gas concentration field and mounted gas detectors (with injectable faults).

Sensor model (system brief): a leak with spread ``s`` gives, at distance ``d`` from its
centre, ``y = 100 (s - d) / s + v`` for ``d <= s`` and ``0`` beyond, ``v`` Gaussian with
standard deviation ``noise``. Several leaks add up; the sum is clipped at 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

FAULT_TYPES = ("stuck", "spike", "dropout")


@dataclass(frozen=True)
class GasLeak:
    """A leak at ``center`` (map metres) with ``spread`` (m) and reading ``noise`` (std)."""

    center: tuple[float, float]
    spread: float = 2.0
    noise: float = 0.5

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

    def mean(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Noise-free contribution at map points (vectorised): 100 (s - d) / s, 0 beyond s."""
        d = np.hypot(np.asarray(x, dtype=float) - self.center[0],
                     np.asarray(y, dtype=float) - self.center[1])
        return np.where(d <= self.spread, 100.0 * (self.spread - d) / self.spread, 0.0)


class GasField:
    """The concentration field of a set of leaks; ``read`` draws one noisy reading."""

    def __init__(self, leaks: Sequence[GasLeak], rng: np.random.Generator | int | None = None):
        self.leaks = list(leaks)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)

    def mean(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Noise-free concentration at map points (vectorised; the ground truth)."""
        total = np.zeros(np.broadcast(np.asarray(x), np.asarray(y)).shape)
        for leak in self.leaks:
            total = total + leak.mean(x, y)
        return total

    def read(self, x: float, y: float) -> float:
        """One reading at ``(x, y)``: each leak within its spread adds its value plus its
        own Gaussian noise (none outside the spread, as in the brief); clipped at 0."""
        total = 0.0
        for leak in self.leaks:
            if math.hypot(x - leak.center[0], y - leak.center[1]) <= leak.spread:
                total += float(leak.mean(x, y))
                if leak.noise > 0:
                    total += float(self.rng.normal(0.0, leak.noise))
        return max(total, 0.0)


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
        return cls(**data)  # type: ignore[arg-type]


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
                return float(fault.value)  # type: ignore[arg-type]
            if self._held is None:
                self._held = fault.value if fault.value is not None else self._last
                if self._held is None:
                    self._held = gas_field.read(*self.position)
            return float(self._held)
        self._held = None  # a later fault holds a fresh value
        self._last = gas_field.read(*self.position)
        return self._last
