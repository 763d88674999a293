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
        """Load a ROS map_server map (``map.yaml`` + image): ``image``, ``resolution``,
        ``origin`` (no rotation), ``negate``, the thresholds, and ``mode: trinary`` (the
        only mode). The image is a PGM, PNG, BMP or JPEG of at most MAX_MAP_CELLS."""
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
        mode = meta.get("mode", "trinary")
        if mode != "trinary":
            raise MapError(
                f"{yaml_path}: mode {mode!r} is not supported (maps are read as trinary: "
                "free, occupied, unknown)"
            )
        image_path = (yaml_path.parent / str(meta["image"])).resolve()
        _check_image(yaml_path, image_path, str(meta["image"]))
        image = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise MapError(f"{yaml_path}: cannot read map image '{meta['image']}'")
        grid = occupancy_from_image(image, negate, occupied_thresh, free_thresh)
        return cls(np.flipud(grid).copy(), resolution, (origin[0], origin[1]))


def _check_image(yaml_path: Path, image_path: Path, name: str) -> None:
    """MapError unless ``image_path`` is a PNG, PNM, BMP or JPEG file of at most
    MAX_MAP_CELLS pixels (found from its header, before any decoding)."""
    if not image_path.is_file():
        raise MapError(f"{yaml_path}: cannot read map image '{name}' (no such file)")
    size = image_size(image_path)
    if size is None:
        raise MapError(f"{yaml_path}: map image '{name}' is not a PGM, PNG, BMP or JPEG image")
    width, height = size
    if width * height > MAX_MAP_CELLS:
        raise MapError(
            f"{yaml_path}: map image '{name}' is {width} x {height} cells; at most "
            f"{MAX_MAP_CELLS} cells are supported (2048 x 2048)"
        )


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


MAX_MAP_CELLS = 1 << 22
"""Largest map accepted, in cells (2048 x 2048: a 100 m x 100 m deck at 0.05 m). The
simulator needs a few hundred bytes a cell, so this bounds its memory near 1 GB; the
image's header is read first, so a small file that would decode to gigabytes is refused
before it is decoded."""


JPEG_HEADER_BYTES = 4 << 20  # how far into a JPEG its frame header is looked for


def image_size(path: Path) -> tuple[int, int] | None:
    """``(width, height)`` from a PNG, PNM (PGM, PPM, PBM), BMP or JPEG header, or None
    for another format or a header that does not parse."""
    try:
        with path.open("rb") as handle:
            head = handle.read(1 << 16)
    except OSError:
        return None
    if head.startswith(b"\x89PNG\r\n\x1a\n") and head[12:16] == b"IHDR":
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if head[:1] == b"P" and head[1:2] in b"123456" and len(head) > 2:
        return _pnm_size(head)
    if head.startswith(b"BM") and len(head) >= 26:
        width = int.from_bytes(head[18:22], "little", signed=True)
        height = int.from_bytes(head[22:26], "little", signed=True)
        return abs(width), abs(height)
    if head.startswith(b"\xff\xd8"):
        # the frame header follows the metadata segments (EXIF, ICC: tens of KB or more)
        size = _jpeg_size(head)
        if size is None and len(head) == 1 << 16:
            with path.open("rb") as handle:
                size = _jpeg_size(handle.read(JPEG_HEADER_BYTES))
        return size
    return None


def _pnm_size(head: bytes) -> tuple[int, int] | None:
    tokens: list[bytes] = []
    for line in head[2:].split(b"\n"):
        tokens += line.split(b"#", 1)[0].split()
        if len(tokens) >= 2:
            break
    try:
        return int(tokens[0]), int(tokens[1])
    except (IndexError, ValueError):
        return None


def _jpeg_size(head: bytes) -> tuple[int, int] | None:
    i = 2
    while i + 9 < len(head):
        if head[i] != 0xFF:
            return None
        marker = head[i + 1]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            return int.from_bytes(head[i + 7 : i + 9], "big"), int.from_bytes(
                head[i + 5 : i + 7], "big"
            )
        i += 2 + int.from_bytes(head[i + 2 : i + 4], "big")
    return None
