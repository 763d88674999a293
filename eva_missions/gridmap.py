"""Occupancy grid maps in ROS map_server format, and the map <-> cell transform.

This is the one place where the map transform is defined; the simulator, the
navigation stack and perception all import it.

Convention: ``GridMap.grid[iy, ix]`` with ``iy`` growing with map *y* (row 0 is the
bottom row of the map, the opposite of the PGM file, whose first row is the top).
Cell values are ``FREE`` (0), ``OCCUPIED`` (100) and ``UNKNOWN`` (-1), as in a ROS
``nav_msgs/OccupancyGrid``. Cell ``(ix, iy)`` covers
``[ox + ix*res, ox + (ix+1)*res) x [oy + iy*res, oy + (iy+1)*res)``.
"""

from __future__ import annotations

import base64
import binascii
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import yaml

FREE = 0
OCCUPIED = 100
UNKNOWN = -1
MAX_WIRE_MAP_BYTES = 64 * 1024 * 1024


class MapError(ValueError):
    """A map file that cannot be used; the message names the file and the fault."""


@dataclass
class GridMap:
    grid: np.ndarray  # int8, (height, width), FREE / OCCUPIED / UNKNOWN
    resolution: float  # metres per cell
    origin: tuple[float, float]  # map coordinates of the lower-left corner of cell (0, 0)

    @property
    def height(self) -> int:
        return int(self.grid.shape[0])

    @property
    def width(self) -> int:
        return int(self.grid.shape[1])

    @property
    def occupied(self) -> np.ndarray:
        mask: np.ndarray = self.grid == OCCUPIED
        return mask

    @property
    def free(self) -> np.ndarray:
        mask: np.ndarray = self.grid == FREE
        return mask

    @property
    def known(self) -> np.ndarray:
        mask: np.ndarray = self.grid != UNKNOWN
        return mask

    def world_to_cell(self, x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices ``(ix, iy)`` (int arrays, or ints for scalars) holding map points."""
        ix = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(int)
        iy = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(int)
        return ix, iy

    def cell_to_world(self, ix: npt.ArrayLike, iy: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Map coordinates of cell centres."""
        x = self.origin[0] + (np.asarray(ix) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(iy) + 0.5) * self.resolution
        return x, y

    def in_bounds(self, ix: npt.ArrayLike, iy: npt.ArrayLike) -> np.ndarray:
        cx, cy = np.asarray(ix), np.asarray(iy)
        inside: np.ndarray = (cx >= 0) & (cy >= 0) & (cx < self.width) & (cy < self.height)
        return inside

    def value_at(self, x: float, y: float) -> int:
        """Cell value at a map point; off the map counts as UNKNOWN."""
        ix, iy = self.world_to_cell(x, y)
        if not self.in_bounds(ix, iy):
            return UNKNOWN
        return int(self.grid[iy, ix])

    def is_free(self, x: float, y: float) -> bool:
        return self.value_at(x, y) == FREE

    def contains(self, x: float, y: float) -> bool:
        """Whether the map point ``(x, y)`` lies on the grid (any finite size: no cast)."""
        xmin, xmax, ymin, ymax = self.extent()
        return xmin <= x < xmax and ymin <= y < ymax

    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the whole grid in map coordinates."""
        x0, y0 = self.origin
        return (x0, x0 + self.width * self.resolution, y0, y0 + self.height * self.resolution)

    def known_bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the known (not UNKNOWN) cells."""
        iy, ix = np.nonzero(self.known)
        x0, y0 = self.origin
        r = self.resolution
        return (
            x0 + ix.min() * r,
            x0 + (ix.max() + 1) * r,
            y0 + iy.min() * r,
            y0 + (iy.max() + 1) * r,
        )

    def copy(self) -> GridMap:
        return GridMap(self.grid.copy(), self.resolution, self.origin)

    def to_png(self) -> bytes:
        """The map as a map_server image in PNG (0 occupied, 254 free, 205 unknown; row 0
        at the top, as in the .pgm): the ``map`` of ``world_info`` on the wire."""
        image = np.full(self.grid.shape, 205, np.uint8)
        image[self.grid == FREE] = 254
        image[self.grid == OCCUPIED] = 0
        ok, png = cv2.imencode(".png", np.flipud(image))
        if not ok:  # pragma: no cover - cv2 always encodes a uint8 image
            raise MapError("cannot encode the map as PNG")
        return png.tobytes()

    @classmethod
    def from_wire(cls, message: object) -> GridMap:
        """The inverse of the wire form ``{resolution, origin, width, height, encoding:
        png, data: base64}``; a malformed one is a MapError."""
        if not isinstance(message, dict) or message.get("encoding") != "png":
            raise MapError("map on the wire must be an object with encoding 'png'")
        try:
            raw = base64.b64decode(str(message["data"]), validate=True)
            resolution = float(message["resolution"])
            origin = [float(v) for v in message["origin"]]
        except (KeyError, ValueError, TypeError, binascii.Error):
            raise MapError("map on the wire lacks resolution, origin or base64 data") from None
        if len(raw) > MAX_WIRE_MAP_BYTES:
            raise MapError(f"map on the wire is larger than {MAX_WIRE_MAP_BYTES} bytes")
        image = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_GRAYSCALE)
        if image is None or resolution <= 0 or len(origin) < 2:
            raise MapError("map on the wire is not a valid PNG with a resolution and origin")
        grid = occupancy_from_image(image, 0, 0.65, 0.196)
        return cls(np.flipud(grid).copy(), resolution, (origin[0], origin[1]))

    @classmethod
    def load(cls, yaml_path: str | Path) -> GridMap:
        """Load a ROS map_server map (``map.yaml`` + image), honouring every field."""
        yaml_path = Path(yaml_path)
        try:
            meta = yaml.safe_load(yaml_path.read_text())
        except OSError as exc:
            raise MapError(f"{yaml_path}: cannot read map file ({exc.strerror})") from None
        except yaml.YAMLError as exc:
            raise MapError(f"{yaml_path}: not valid YAML ({_yaml_problem(exc)})") from None
        if not isinstance(meta, dict):
            raise MapError(f"{yaml_path}: a map file must be a mapping")
        for key in ("image", "resolution", "origin"):
            if key not in meta:
                raise MapError(f"{yaml_path}: missing key '{key}'")
        try:
            resolution = float(meta["resolution"])
            origin = [float(v) for v in meta["origin"]]
            negate = int(meta.get("negate", 0))
            occupied_thresh = float(meta.get("occupied_thresh", 0.65))
            free_thresh = float(meta.get("free_thresh", 0.196))
        except (TypeError, ValueError):
            raise MapError(
                f"{yaml_path}: resolution, origin and thresholds must be numbers"
            ) from None
        if not 0 < resolution < math.inf or len(origin) < 2:  # nan fails too
            raise MapError(f"{yaml_path}: resolution must be > 0 and origin [x, y, yaw]")
        if not all(math.isfinite(v) for v in origin):
            raise MapError(f"{yaml_path}: origin must be finite numbers")
        if not 0 <= free_thresh < occupied_thresh <= 1:
            raise MapError(
                f"{yaml_path}: thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1, "
                f"got free_thresh {free_thresh:g}, occupied_thresh {occupied_thresh:g}"
            )
        if len(origin) > 2 and abs(origin[2]) > 1e-9:
            raise MapError(f"{yaml_path}: rotated map origins are not supported")
        image_path = (yaml_path.parent / str(meta["image"])).resolve()
        image = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE) if image_path.is_file() else None
        if image is None:
            raise MapError(f"{yaml_path}: cannot read map image '{meta['image']}'")
        grid = occupancy_from_image(image, negate, occupied_thresh, free_thresh)
        return cls(np.flipud(grid).copy(), resolution, (origin[0], origin[1]))


def occupancy_from_image(
    image: np.ndarray, negate: int, occupied_thresh: float, free_thresh: float
) -> np.ndarray:
    """map_server's trinary interpretation of a greyscale image."""
    pixels = image.astype(np.float64)
    p_occupied = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
    grid = np.full(image.shape, UNKNOWN, dtype=np.int8)
    grid[p_occupied > occupied_thresh] = OCCUPIED
    grid[p_occupied < free_thresh] = FREE
    return grid


def _yaml_problem(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"line {mark.line + 1}: {problem}" if mark else problem
