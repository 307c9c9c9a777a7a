"""Obstacles from a georeferenced map image (the paper's steps 1-3).

1. detection: pixels within `tolerance` (Euclidean RGB distance) of the obstacle colour;
2. separation: connected components of that mask (scikit-image `label`, 4-connected);
3. extraction: each component's outline by marching squares (`find_contours` at 0.5,
   which runs along pixel edges) simplified by `approximate_polygon` (a quarter pixel),
   then pixel -> map coordinates through the georeference.

Georeference: `bounds=(south, west, north, east)` of the image's outer edges in degrees,
or a world file beside the image (`.pgw`/`.jgw`/`.wld`: A, D, B, E, C, F; C, F the centre
of the upper-left pixel) in `crs` (default EPSG:4326 degrees). The image's extent is the
map boundary.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon
from shapely.validation import explain_validity

from planner.errors import PlanError
from planner.maps import ObstacleMap

# (rows, cols) of pixel centres -> (lat, lon) degrees, arrays of the same shape
PixelToLatLon = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

# Largest image read, in pixels (50 Mpx, e.g. 7000 x 7000: 7 km square at 1 m per pixel).
# Reading costs about 10 bytes per pixel at its peak (PIL's decoded image, our RGB bytes, the
# mask, int32 labels; it was ~92 with float arrays), so this bounds it at about 500 MB; a
# bigger map should be cropped or resampled first. Checked from the image header, before
# anything is decoded.
MAX_PIXELS = 50_000_000
MASK_ROWS = 512  # rows per block when comparing colours: bounds the temporary arrays

WORLD_SUFFIXES = {".png": (".pgw", ".pngw", ".wld"), ".jpg": (".jgw", ".jpgw", ".wld"), ".jpeg": (".jgw", ".jpegw", ".wld")}
MIN_PIXELS = 4


def parse_color(text: str) -> np.ndarray:
    t = text.strip().lstrip("#")
    if len(t) != 6:
        raise PlanError(f"colour {text!r}: expected #RRGGBB")
    try:
        return np.array([int(t[i:i + 2], 16) for i in (0, 2, 4)], dtype=float)
    except ValueError:
        raise PlanError(f"colour {text!r}: expected #RRGGBB hexadecimal") from None


def _too_big(path: Path, pixels: int, size: tuple[int, int] | None = None) -> str:
    dims = f"{size[0]} x {size[1]} = " if size else ""
    return (f"{path}: image of {dims}{pixels / 1e6:.0f} Mpx is larger than the "
            f"{MAX_PIXELS / 1e6:.0f} Mpx limit: crop or resample it")


def _check_size(path: Path, w: int, h: int) -> None:
    if w * h > MAX_PIXELS:
        raise PlanError(_too_big(path, w * h, (w, h)))


def _bomb_pixels(exc: Exception) -> int | None:
    # "Image size (225000000 pixels) exceeds limit ...": PIL gives the count, not w x h
    import re

    m = re.search(r"\((\d+) pixels\)", str(exc))
    return int(m.group(1)) if m else None


def colour_mask(rgb: np.ndarray, target: np.ndarray, tolerance: float) -> np.ndarray:
    """Pixels within `tolerance` (Euclidean RGB distance) of `target`, block by block.

    Integer squared distances on blocks of MASK_ROWS rows: the whole-image float arrays
    of before cost about 80 bytes per pixel.
    """
    h = rgb.shape[0]
    mask = np.empty(rgb.shape[:2], dtype=bool)
    t = np.asarray(target, dtype=np.int32)
    limit = tolerance * tolerance
    for r in range(0, h, MASK_ROWS):
        d = rgb[r:r + MASK_ROWS].astype(np.int32) - t
        mask[r:r + MASK_ROWS] = np.einsum("ijk,ijk->ij", d, d) <= limit
    return mask


def read_world_file(path: Path) -> np.ndarray:
    """The six world-file numbers A, D, B, E, C, F."""
    try:
        values = [float(v) for v in path.read_text(encoding="utf-8").split()]
    except (OSError, ValueError) as exc:
        raise PlanError(f"{path}: not a world file (six numbers A D B E C F)") from exc
    if len(values) != 6:
        raise PlanError(f"{path}: a world file has 6 numbers, found {len(values)}")
    return np.array(values)


def _georeference(path: Path, shape: tuple[int, int], bounds: Sequence[float] | None,
                  crs: str) -> PixelToLatLon:
    """A function (rows, cols) -> (lat, lon) for pixel-centre index coordinates."""
    h, w = shape
    if bounds is not None:
        s, west, n, e = (float(v) for v in bounds)
        if not (-90 <= s < n <= 90 and -180 <= west < e <= 180):
            raise PlanError(f"{path}: bounds {bounds} must be south < north, west < east in degrees")

        def to_latlon(r: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return n - (np.asarray(r) + 0.5) * (n - s) / h, west + (np.asarray(c) + 0.5) * (e - west) / w

        return to_latlon
    for suffix in WORLD_SUFFIXES.get(path.suffix.lower(), (".wld",)):
        world = path.with_suffix(suffix)
        if world.exists():
            return _world_transform(path, read_world_file(world), crs)
    raise PlanError(f"{path}: image without georeference: give --bounds S,W,N,E or a world file "
                    f"({path.with_suffix(WORLD_SUFFIXES.get(path.suffix.lower(), ('.wld',))[0]).name}) beside it")


def _world_transform(path: Path, world: np.ndarray, crs: str) -> PixelToLatLon:
    A, D, B, E, C, F = world
    transform = None
    if crs.upper() not in ("EPSG:4326", "WGS84"):
        from pyproj import Transformer
        from pyproj.exceptions import CRSError

        try:
            transform = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        except CRSError as exc:
            raise PlanError(f"{path}: unknown CRS {crs!r} for its world file") from exc

    def to_latlon(r: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, c = np.asarray(r, float), np.asarray(c, float)
        x, y = A * c + B * r + C, D * c + E * r + F
        if transform is not None:
            x, y = transform.transform(x, y)
        return y, x

    return to_latlon


def extract_polygons(mask: np.ndarray, tolerance_px: float = 0.25) -> list[np.ndarray]:
    """Outlines (row, col) of the mask's connected components, one array per component."""
    from scipy import ndimage
    from skimage.measure import approximate_polygon, find_contours, regionprops

    # 4-connected components; int32 labels (skimage's label makes int64: 8 bytes per pixel)
    labels, _ = ndimage.label(mask, structure=ndimage.generate_binary_structure(2, 1), output=np.int32)
    outlines = []
    for region in regionprops(labels):
        if region.area < MIN_PIXELS:
            continue
        r0, c0, r1, c1 = region.bbox
        sub = np.pad(labels[r0:r1, c0:c1] == region.label, 1).astype(np.float32)
        contours = find_contours(sub, 0.5, fully_connected="low")
        if not contours:
            continue
        outer = max(contours, key=lambda c: Polygon(c).area if len(c) >= 3 else 0.0)
        ring = approximate_polygon(outer, tolerance=tolerance_px)
        outlines.append(ring + np.array([r0 - 1, c0 - 1]))
    return outlines


def load_image_map(
    path: str | Path,
    bounds: Sequence[float] | None = None,
    color: str | None = None,
    tolerance: float | None = None,
    crs: str | None = None,
) -> ObstacleMap:
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    target = parse_color(color or "#ffff00")
    tol = 60.0 if tolerance is None else float(tolerance)
    if not 0 <= tol <= 442:
        raise PlanError(f"colour tolerance {tol} must be in 0..442")
    try:
        with warnings.catch_warnings():  # PIL warns above 89 Mpx; our own limit is lower
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(path)  # reads the header only
        with im:
            _check_size(path, *im.size)
            # uint8, 3 bytes per pixel (PIL holds 4); no extra copy when it is RGB already
            rgb = np.asarray(im if im.mode == "RGB" else im.convert("RGB"))
    except FileNotFoundError as exc:
        raise PlanError(f"{path}: no such image") from exc
    except Image.DecompressionBombError as exc:  # PIL's own limit, above ours: same message
        pixels = _bomb_pixels(exc)
        raise PlanError(_too_big(path, pixels) if pixels else f"{path}: image too large ({exc})") from None
    except (UnidentifiedImageError, OSError) as exc:
        raise PlanError(f"{path}: not a readable PNG/JPEG image ({exc})") from exc
    del im  # free PIL's copy of the pixels
    to_latlon = _georeference(path, rgb.shape[:2], bounds, crs or "EPSG:4326")
    mask = colour_mask(rgb, target, tol)
    del rgb
    h, w = mask.shape
    edge_r = np.array([-0.5, -0.5, h - 0.5, h - 0.5])
    edge_c = np.array([-0.5, w - 0.5, w - 0.5, -0.5])
    lat, lon = to_latlon(edge_r, edge_c)
    boundary = Polygon(np.column_stack([lon, lat]))
    obstacles, names = [], []
    for i, ring in enumerate(extract_polygons(mask)):
        lat, lon = to_latlon(ring[:, 0], ring[:, 1])
        poly = Polygon(np.column_stack([lon, lat]))
        if not poly.is_valid:
            raise PlanError(f"{path}: obstacle {i}: outline is not a valid polygon ({explain_validity(poly)})")
        obstacles.append(poly)
        names.append(f"image obstacle {i}")
    if not obstacles:
        raise PlanError(f"{path}: no pixels of colour {color or '#ffff00'} (tolerance {tol:g}): no obstacles found")
    return ObstacleMap(boundary, obstacles, str(path), path.stem, None, None, names)
