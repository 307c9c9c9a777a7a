"""The local metric frame: ENU metres centred on the takeoff point.

An azimuthal equidistant projection centred on takeoff (pyproj) keeps distances from the
origin exact and distorts others by far less than a millimetre over a few kilometres;
the GPS -> xyz -> GPS round trip is exact to well under 1 mm over 10 km.
"""

from __future__ import annotations

import math
import re
from typing import Any, overload

import numpy as np
from pyproj import Proj

from planner.errors import PlanError


class LocalFrame:
    """WGS84 latitude/longitude <-> local east/north metres around an origin."""

    def __init__(self, lat0: float, lon0: float, alt0_m: float = 0.0) -> None:
        if not (-90.0 < lat0 < 90.0 and -180.0 <= lon0 <= 180.0):
            raise PlanError(f"origin {lat0}, {lon0} is not a valid latitude, longitude")
        self.lat0, self.lon0, self.alt0_m = float(lat0), float(lon0), float(alt0_m)
        # A bare projection (no CRS-to-CRS operation search): about 1 ms to set up.
        self._proj = Proj(proj="aeqd", lat_0=self.lat0, lon_0=self.lon0, x_0=0, y_0=0, ellps="WGS84", units="m")

    @overload
    def to_local(self, lat: float, lon: float) -> tuple[float, float]: ...
    @overload
    def to_local(self, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def to_local(self, lat: float | np.ndarray, lon: float | np.ndarray) -> tuple[Any, Any]:
        """(lat, lon) degrees -> (x east, y north) metres; scalars or arrays."""
        x, y = self._proj(lon, lat)
        return x, y

    @overload
    def to_gps(self, x: float, y: float) -> tuple[float, float]: ...
    @overload
    def to_gps(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def to_gps(self, x: float | np.ndarray, y: float | np.ndarray) -> tuple[Any, Any]:
        """(x east, y north) metres -> (lat, lon) degrees; scalars or arrays."""
        lon, lat = self._proj(x, y, inverse=True)
        return lat, lon

    def latlon_to_xy(self, latlon: np.ndarray) -> np.ndarray:
        """(N, 2) [lat, lon] -> (N, 2) [x, y]."""
        arr = np.asarray(latlon, dtype=float).reshape(-1, 2)
        x, y = self.to_local(arr[:, 0], arr[:, 1])
        return np.column_stack([x, y])

    def xy_to_latlon(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) [x, y] -> (N, 2) [lat, lon]."""
        arr = np.asarray(xy, dtype=float).reshape(-1, 2)
        lat, lon = self.to_gps(arr[:, 0], arr[:, 1])
        return np.column_stack([lat, lon])


# Altitudes (m AMSL) a takeoff point can have: the Dead Sea shore is at about -430 m, and
# nothing a multirotor of ours flies from is above 10 km; beyond that a value is a typo.
ALT_RANGE_M = (-500.0, 10_000.0)

# A command-line value made only of numbers and commas ("-33.86,151.2", "-1e-3,5"): argparse
# takes anything starting with '-' for an option unless it is a bare negative number, so the
# parsers of `eepp` and `python -m sitl` use this to let negative coordinates through.
NUMBER_LIST_PATTERN = re.compile(
    r"^-\s*\d*\.?\d+(?:[eE][-+]?\d+)?(?:\s*,\s*[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?)*$"
)


def _at(what: str, text: str) -> str:
    """The start of a message: the option or field (if named) and the value as typed."""
    return f"{what} {text!r}" if what else repr(text)


def _numbers(text: str, count: int) -> tuple[float, ...] | None:
    """`count` finite comma-separated numbers, None if `text` is not that."""
    try:
        values = tuple(float(p) for p in str(text).split(","))
    except ValueError:
        return None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        return None
    return values


def parse_latlon(text: str, *, with_alt: bool = False, what: str = ""
                 ) -> tuple[float, float] | tuple[float, float, float]:
    """"LAT,LON" (or "LAT,LON,ALT" with `with_alt`) in degrees (and m) -> a range-checked tuple.

    The one parser of typed coordinates (planner, the CLI, the app, the built-in vehicle).
    Raises PlanError with a message naming `what` (the option or field, if given) and the value.
    """
    at = _at(what, text)
    values = _numbers(text, 3 if with_alt else 2)
    if values is None:
        shape, example = ("LAT,LON,ALT", "-33.8568,151.2153,20") if with_alt else ("LAT,LON", "-33.8568,151.2153")
        raise PlanError(f"{at}: expected {shape} in degrees{' and metres' if with_alt else ''}, e.g. {example}")
    lat, lon = values[0], values[1]
    if not -90.0 <= lat <= 90.0:
        raise PlanError(f"{at}: latitude {lat:g} is outside -90..90")
    if not -180.0 <= lon <= 180.0:
        raise PlanError(f"{at}: longitude {lon:g} is outside -180..180")
    if not with_alt:
        return lat, lon
    alt = values[2]
    lo, hi = ALT_RANGE_M
    if not lo <= alt <= hi:
        raise PlanError(f"{at}: altitude {alt:g} m is outside {lo:g}..{hi:g} m")
    return lat, lon, alt


def parse_bounds(text: str, what: str = "") -> tuple[float, float, float, float]:
    """"S,W,N,E" in degrees -> (south, west, north, east), range-checked."""
    at = _at(what, text)
    values = _numbers(text, 4)
    if values is None:
        raise PlanError(f"{at}: expected S,W,N,E in degrees, e.g. -33.86,151.20,-33.85,151.22")
    s, w, n, e = values
    if not (-90.0 <= s < n <= 90.0):
        raise PlanError(f"{at}: needs -90 <= south < north <= 90")
    if not (-180.0 <= w < e <= 180.0):
        raise PlanError(f"{at}: needs -180 <= west < east <= 180")
    return s, w, n, e
