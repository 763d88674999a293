"""World files (``worlds/<name>/world.yaml``, version 1): the map plus what is not in it.

Every fault in a world file is a ``WorldError`` whose one-line message names the file
and the problem; the command line turns it into exit status 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eva_missions.gridmap import FREE, GridMap, MapError
from eva_missions.language.errors import MissionError
from eva_missions.language.yaml_loader import load_yaml_text
from eva_missions.robot import WAFFLE_PI
from sim_backend.gas import Fault, GasDetector, GasLeak
from sim_backend.geometry import MATERIALS, Obstacle
from sim_backend.lidar import LidarConfig
from sim_backend.odometry import SPEC_KEYS as ODOMETRY_KEYS
from sim_backend.odometry import Odometry

WORLD_KEYS = {
    "version",
    "name",
    "map",
    "robot",
    "robots",
    "lidar",
    "obstacles",
    "gas_leaks",
    "gas_detectors",
    "dock",
    "odometry",
    "wall_reflectivity",
}
OBSTACLE_KEYS = {
    "shape",
    "center",
    "size",
    "yaw",
    "radius",
    "height",
    "color",
    "name",
    "reflectivity",
    "material",
}
# Files are read whole: a world or map file larger than this is refused before reading
# (a path to /dev/zero or a multi-gigabyte file must not hang the simulator).
MAX_FILE_BYTES = 4 << 20
LIDAR_PRESETS = ("standard", "ideal", "high")
FLEET_ROBOT_KEYS = ("name", "start", "dock", "battery")


class WorldError(ValueError):
    """A world file that cannot be used."""


@dataclass(frozen=True)
class FleetRobot:
    """One robot of a fleet world (``robots:``): its name (the key prefix ``eva/<name>``),
    where it starts, its dock (None: the world's ``dock:``, if any) and battery level."""

    name: str
    start: tuple[float, float, float]
    dock: tuple[float, float, float] | None = None
    battery: float = 1.0


@dataclass
class World:
    path: Path
    name: str
    map_path: Path
    grid: GridMap
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lidar: LidarConfig = field(default_factory=lambda: LidarConfig.preset("standard"))
    lidar_name: str = "standard"
    obstacles: list[Obstacle] = field(default_factory=list)
    gas_leaks: list[GasLeak] = field(default_factory=list)
    gas_detectors: list[GasDetector] = field(default_factory=list)
    dock: tuple[float, float, float] | None = None
    battery: float = 1.0  # level at the start
    odometry: dict[str, Any] = field(default_factory=dict)
    wall_reflectivity: float = 0.8  # painted walls at the LiDAR's near infrared
    # A fleet world's robots (``robots:``); empty for the single ``robot:``. With a fleet,
    # ``start``, ``dock`` and ``battery`` above are the first robot's.
    robots: list[FleetRobot] = field(default_factory=list)

    @property
    def robot_names(self) -> list[str]:
        return [r.name for r in self.robots]

    def for_robot(self, name: str) -> World:
        """The world as robot ``name`` of a fleet sees it: its own start, dock, battery."""
        from dataclasses import replace

        robot = next((r for r in self.robots if r.name == name), None)
        if robot is None:
            known = ", ".join(self.robot_names) or "none: a single-robot world"
            raise WorldError(f"{self.path}: no robot '{name}' in this world (robots: {known})")
        return replace(self, start=robot.start, dock=robot.dock or self.dock, battery=robot.battery)

    def describe(self) -> dict[str, Any]:
        """What a backend may tell the executive: no hidden objects, no leaks."""
        return {
            "world": self.name,
            "map": str(self.map_path),
            "start": list(self.start),
            "dock": list(self.dock) if self.dock else None,
            "gas_detectors": [
                {"id": d.id, "position": list(d.position)} for d in self.gas_detectors
            ],
        }


def read_text_file(path: Path, what: str, error: type[ValueError]) -> str:
    """The text of a regular file of at most ``MAX_FILE_BYTES``, read with a bound.

    Anything else raises ``error`` with a one-line message naming ``path``: a missing
    file, a device or pipe, a file too large, bytes that are not UTF-8 text.
    """
    try:
        if not path.is_file():
            problem = "no such file" if not path.exists() else "not a regular file"
            raise error(f"{path}: cannot read {what} ({problem})")
        with path.open("rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise error(f"{path}: {what} larger than {MAX_FILE_BYTES >> 20} MiB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file") from None
    if "\x00" in text:
        raise error(f"{path}: not a text file")
    return text


def load_world(path: str | Path) -> World:
    path = Path(path)
    if path.is_dir():
        path = path / "world.yaml"
    text = read_text_file(path, "world file", WorldError)  # a folder, a device, binary
    try:
        # The mission files' loader: a duplicate key, a tab or a bad byte is named with
        # its line and column, and PyYAML's reason comes with it.
        data = load_yaml_text(text, str(path), "world file").to_python()
    except MissionError as exc:
        raise WorldError(str(exc).splitlines()[0]) from None
    return _parse(path, data)


def _parse(path: Path, data: Any) -> World:
    def fail(message: str) -> WorldError:
        return WorldError(f"{path}: {message}")

    if not isinstance(data, dict):
        raise fail("a world file must be a mapping")
    unknown = sorted(set(data) - WORLD_KEYS)
    if unknown:
        raise fail(f"unknown key '{unknown[0]}' (known: {', '.join(sorted(WORLD_KEYS))})")
    if data.get("version", 1) != 1:
        raise fail(f"version {data['version']} is not supported (expected 1)")
    if "map" not in data or not isinstance(data["map"], str):
        raise fail("'map' (path of a ROS map_server yaml) is required")
    map_path = (path.parent / data["map"]).resolve()
    try:
        # GridMap.load reads the map file whole: bound it here first.
        read_text_file(map_path, "map file", MapError)
        grid = GridMap.load(map_path)
    except MapError as exc:
        raise fail(f"map: {exc}") from None
    world = World(
        path=path, name=str(data.get("name", path.parent.name)), map_path=map_path, grid=grid
    )
    if "robot" in data and "robots" in data:
        raise fail(
            "'robot' and 'robots' together: give one robot as 'robot:' or a fleet as 'robots:'"
        )
    robot = data.get("robot", {}) or {}
    if not isinstance(robot, dict) or set(robot) - {"start", "battery"}:
        raise fail("'robot' must be a mapping with 'start: [x, y, yaw]' and 'battery: level'")
    if "start" in robot:
        world.start = _pose(robot["start"], "robot.start", fail)
    if "battery" in robot:
        world.battery = _number(robot["battery"], "robot.battery", fail)
        if not 0.0 <= world.battery <= 1.0:
            raise fail("robot.battery must be a level between 0 and 1")
    world.lidar_name, world.lidar = _lidar(data.get("lidar", "standard"), fail)
    if "wall_reflectivity" in data:
        world.wall_reflectivity = _fraction(data["wall_reflectivity"], "wall_reflectivity", fail)
    obstacles = _list(data, "obstacles", fail)
    world.obstacles = [_obstacle(o, i, fail) for i, o in enumerate(obstacles)]
    names = [o["name"] for o in obstacles if o.get("name") is not None]
    twice = next((name for i, name in enumerate(names) if name in names[:i]), None)
    if twice is not None:
        raise fail(f"obstacles: the name '{twice}' is given twice")
    world.gas_leaks = [_leak(o, i, fail) for i, o in enumerate(_list(data, "gas_leaks", fail))]
    world.gas_detectors = [
        _detector(o, i, fail) for i, o in enumerate(_list(data, "gas_detectors", fail))
    ]
    ids = [d.id for d in world.gas_detectors]
    if len(set(ids)) != len(ids):
        raise fail("gas_detectors: detector ids must be unique")
    if data.get("dock") is not None:
        world.dock = _pose(data["dock"], "dock", fail)
    if "robots" in data:
        world.robots = _fleet(data["robots"], fail)
        first = world.robots[0]
        world.start, world.battery = first.start, first.battery
        world.dock = first.dock or world.dock
    world.odometry = _odometry(data.get("odometry", {}) or {}, world.start, fail)
    _check_placement(world, fail)
    return world


def _fleet(value: Any, fail) -> list[FleetRobot]:
    """The ``robots:`` list: names unique and valid robot names, starts checked later."""
    from eva_missions.protocol import ProtocolError, check_robot_name

    if not isinstance(value, list) or not value:
        raise fail("'robots' must be a non-empty list of {name, start: [x, y, yaw], dock, battery}")
    robots: list[FleetRobot] = []
    for i, item in enumerate(value):
        what = f"robots[{i}]"
        if not isinstance(item, dict):
            raise fail(f"{what} must be a mapping with name, start: [x, y, yaw], dock, battery")
        unknown = sorted(str(k) for k in set(item) - set(FLEET_ROBOT_KEYS))
        if unknown:
            raise fail(f"{what}: unknown key '{unknown[0]}' (known: {', '.join(FLEET_ROBOT_KEYS)})")
        name = item.get("name")
        if not isinstance(name, str):
            raise fail(f"{what}.name is required: a robot name such as 'alpha'")
        try:
            check_robot_name(name)
        except ProtocolError as exc:
            raise fail(f"{what}.name: {exc}") from None
        for j, other in enumerate(robots):
            if other.name == name:
                raise fail(f"{what}.name '{name}' is already robots[{j}]'s: names must be unique")
        if "start" not in item:
            raise fail(f"{what}.start is required: [x, y, yaw]")
        start = _pose(item["start"], f"{what}.start", fail)
        dock = None if item.get("dock") is None else _pose(item["dock"], f"{what}.dock", fail)
        battery = 1.0
        if "battery" in item:
            battery = _number(item["battery"], f"{what}.battery", fail)
            if not 0.0 <= battery <= 1.0:
                raise fail(f"{what}.battery must be a level between 0 and 1")
        robots.append(FleetRobot(name, start, dock, battery))
    return robots


def _list(data: dict, key: str, fail) -> list:
    value = data.get(key, []) or []
    if not isinstance(value, list):
        raise fail(f"'{key}' must be a list")
    return value


def _number(value: Any, what: str, fail) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise fail(f"{what} must be a number, got {value!r}")
    return float(value)


def _point(value: Any, what: str, fail) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise fail(f"{what} must be [x, y]")
    return (_number(value[0], what, fail), _number(value[1], what, fail))


def _pose(value: Any, what: str, fail) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) not in (2, 3):
        raise fail(f"{what} must be [x, y, yaw]")
    nums = [_number(v, what, fail) for v in value]
    return (nums[0], nums[1], nums[2] if len(nums) == 3 else 0.0)


def _odometry(value: Any, start: tuple[float, float, float], fail) -> dict[str, Any]:
    """The ``odometry:`` mapping, checked by building the odometry it describes."""
    if not isinstance(value, dict) or set(value) - set(ODOMETRY_KEYS):
        raise fail(f"'odometry' must be a mapping with keys among: {', '.join(ODOMETRY_KEYS)}")
    for key, item in value.items():
        items = item if isinstance(item, list) else [item]
        if key != "preset":
            for number in items:
                _number(number, f"odometry.{key}", fail)
    try:
        Odometry.from_spec(start, value, 0)
    except (TypeError, ValueError) as exc:
        raise fail(f"odometry: {exc}") from None
    return value


def _fraction(value: Any, what: str, fail) -> float:
    number = _number(value, what, fail)
    if not 0.0 <= number <= 1.0:
        raise fail(f"{what} must be between 0 and 1, got {number:g}")
    return number


def _lidar(value: Any, fail) -> tuple[str, LidarConfig]:
    if isinstance(value, str):
        if value not in LIDAR_PRESETS:
            raise fail(f"lidar '{value}' is not one of: {', '.join(LIDAR_PRESETS)}")
        return value, LidarConfig.preset(value)
    if isinstance(value, dict):
        try:
            return "custom", LidarConfig.from_mapping(value)
        except ValueError as exc:
            raise fail(f"lidar: {exc}") from None
    raise fail(f"'lidar' must be one of {', '.join(LIDAR_PRESETS)} or a mapping of parameters")


def _obstacle(value: Any, index: int, fail) -> Obstacle:
    what = f"obstacles[{index}]"
    if not isinstance(value, dict):
        raise fail(f"{what} must be a mapping")
    unknown = sorted(set(value) - OBSTACLE_KEYS)
    if unknown:
        raise fail(f"{what}: unknown key '{unknown[0]}'")
    shape = value.get("shape")
    if shape not in ("box", "cylinder"):
        raise fail(f"{what}: shape must be 'box' or 'cylinder'")
    center = _point(value.get("center"), f"{what}.center", fail)
    height = _number(value.get("height", 0.5), f"{what}.height", fail)
    color = value.get("color", [200, 200, 200])
    if (
        not isinstance(color, list)
        or len(color) != 3
        or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in color)
    ):
        raise fail(f"{what}.color must be [r, g, b] with integers 0..255")
    name = value.get("name")
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise fail(f"{what}.name must be a non-empty string (a label for people)")
    other_shape = {"box": ("radius",), "cylinder": ("size", "yaw")}[shape]
    extra = [key for key in other_shape if key in value]
    if extra:
        raise fail(f"{what}: a {shape} has no '{extra[0]}'")
    kwargs: dict[str, Any] = {}
    if shape == "box":
        size = _point(value.get("size"), f"{what}.size", fail)
        if min(size) <= 0:
            raise fail(f"{what}.size must be positive")
        kwargs = {"size": size, "yaw": _number(value.get("yaw", 0.0), f"{what}.yaw", fail)}
    else:
        radius = _number(value.get("radius"), f"{what}.radius", fail)
        if radius <= 0:
            raise fail(f"{what}.radius must be positive")
        kwargs = {"radius": radius}
    if height <= 0:
        raise fail(f"{what}.height must be positive")
    kwargs["reflectivity"] = _fraction(value.get("reflectivity", 0.5), f"{what}.reflectivity", fail)
    material = value.get("material", "matte")
    if material not in MATERIALS:
        raise fail(f"{what}.material must be one of: {', '.join(MATERIALS)}")
    kwargs["material"] = material
    return Obstacle(shape=shape, center=center, height=height, color=tuple(color), **kwargs)


def _leak(value: Any, index: int, fail) -> GasLeak:
    what = f"gas_leaks[{index}]"
    if not isinstance(value, dict):
        raise fail(f"{what} must be a mapping with center, spread, noise (and model, ...)")
    spread = _number(value.get("spread", 2.0), f"{what}.spread", fail)
    noise = _number(value.get("noise", 0.5), f"{what}.noise", fail)
    if spread <= 0 or noise < 0:
        raise fail(f"{what}: spread must be > 0 and noise >= 0")
    center = _point(value.get("center"), f"{what}.center", fail)
    try:  # the dispersion model's keys (model: cone | filament, wind, ...) are gas.py's
        return GasLeak.from_mapping({**value, "center": center, "spread": spread, "noise": noise})
    except ValueError as exc:
        raise fail(f"{what}: {exc}") from None


def _detector(value: Any, index: int, fail) -> GasDetector:
    what = f"gas_detectors[{index}]"
    if not isinstance(value, dict) or set(value) - {"id", "position", "fault"}:
        raise fail(f"{what} must be a mapping with id, position and optional fault")
    det_id = value.get("id")
    if not isinstance(det_id, str) or not det_id or "/" in det_id or "*" in det_id:
        raise fail(f"{what}.id must be a non-empty string without '/' or '*'")
    fault = None
    if value.get("fault") is not None:
        spec = value["fault"]
        if not isinstance(spec, dict) or set(spec) - {"type", "at", "duration", "value"}:
            raise fail(f"{what}.fault must be a mapping with type, at, duration, value")
        kind: Any = spec.get("type")  # user input: Fault says what is wrong with it
        try:
            fault = Fault(
                type=kind,
                at=_number(spec.get("at", 0.0), f"{what}.fault.at", fail),
                duration=_number(spec.get("duration", 1e9), f"{what}.fault.duration", fail),
                value=None
                if spec.get("value") is None
                else _number(spec["value"], f"{what}.fault.value", fail),
            )
        except ValueError as exc:
            raise fail(f"{what}.fault: {exc}") from None
    return GasDetector(
        id=det_id, position=_point(value.get("position"), f"{what}.position", fail), fault=fault
    )


def _check_placement(world: World, fail) -> None:
    from sim_backend.footprint import overlap

    grid = world.grid
    for i, obstacle in enumerate(world.obstacles):
        _on_map(grid, obstacle.center, f"obstacles[{i}] at", fail)
    for i, leak in enumerate(world.gas_leaks):
        _on_map(grid, leak.center, f"gas_leaks[{i}].center", fail, unknown_ok=True)
    starts = [(f"robots[{i}].start", r.start) for i, r in enumerate(world.robots)]
    docks = [(f"robots[{i}].dock", r.dock) for i, r in enumerate(world.robots) if r.dock]
    if world.dock is not None and world.dock not in [dock for _, dock in docks]:
        docks.insert(0, ("dock", world.dock))  # (a fleet's first robot's, when it has one)
    for what, (x, y, _) in (starts or [("robot.start", world.start)]) + docks:
        if not grid.is_free(x, y):
            raise fail(f"{what} ({x:g}, {y:g}) is not in free space of the map")
        clearance = _wall_clearance(grid, x, y)
        if clearance < WAFFLE_PI.inscribed_radius:
            raise fail(
                f"{what} ({x:g}, {y:g}) is {clearance:.2f} m from a wall: the robot "
                f"(inscribed radius {WAFFLE_PI.inscribed_radius:.2f} m) cannot stand there"
            )
        for i, obstacle in enumerate(world.obstacles):
            reach = obstacle.bounding_radius() + 0.15
            near = math.hypot(obstacle.center[0] - x, obstacle.center[1] - y) < reach
            if near and bool(obstacle.contains(*_robot_disc(x, y)).any()):
                raise fail(f"{what} ({x:g}, {y:g}) is inside obstacles[{i}]")
    for i, (what, pose) in enumerate(starts):
        for j in range(i):
            if overlap(pose, starts[j][1]):
                x, y, _ = pose
                raise fail(
                    f"{what} ({x:g}, {y:g}): the robot would overlap robots[{j}] "
                    f"('{world.robots[j].name}') at its start"
                )
    for det in world.gas_detectors:
        _on_map(grid, det.position, f"gas detector '{det.id}' at", fail)


def _on_map(
    grid: GridMap, point: tuple[float, float], what: str, fail, unknown_ok: bool = False
) -> None:
    """WorldError unless ``point`` is on the map (and, unless ``unknown_ok``, on a known
    cell): the message says which, and where the map is."""
    x, y = point
    if not grid.contains(x, y):
        xmin, xmax, ymin, ymax = grid.extent()
        raise fail(
            f"{what} ({x:g}, {y:g}) is outside the map (x {xmin:g} to {xmax:g}, "
            f"y {ymin:g} to {ymax:g})"
        )
    if not unknown_ok and grid.value_at(x, y) == -1:
        raise fail(f"{what} ({x:g}, {y:g}) is on an unknown cell of the map")


def _wall_clearance(grid: GridMap, x: float, y: float) -> float:
    """Distance (m) from ``(x, y)`` to the nearest cell that is not free (off the map
    counts), as the costmap measures it (cell centres, less half a cell), looked for out
    to a little beyond the robot's inscribed radius."""
    res = grid.resolution
    reach = int(math.ceil(WAFFLE_PI.inscribed_radius / res)) + 2
    cell_x, cell_y = grid.world_to_cell(x, y)
    ix, iy = int(cell_x), int(cell_y)
    rows = np.arange(iy - reach, iy + reach + 1)
    cols = np.arange(ix - reach, ix + reach + 1)
    r, c = np.meshgrid(rows, cols, indexing="ij")
    inside = grid.in_bounds(c, r)
    solid = ~inside
    solid[inside] = grid.grid[r[inside], c[inside]] != FREE
    if not solid.any():
        return math.inf
    d = np.hypot(r[solid] - iy, c[solid] - ix).min() * res - 0.5 * res
    return max(float(d), 0.0)


def _robot_disc(x: float, y: float, radius: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """Points of the robot's inscribed disc (centre and rim) at a start position."""
    angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    xs = np.concatenate(([x], x + radius * np.cos(angles)))
    ys = np.concatenate(([y], y + radius * np.sin(angles)))
    return xs, ys
