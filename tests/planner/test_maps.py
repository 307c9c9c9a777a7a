"""Map input: GeoJSON, KML as Google Earth saves it, georeferenced images, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from PIL import Image
from shapely.geometry import Polygon

from planner.errors import PlanError
from planner.imagemap import load_image_map
from planner.maps import load_map

RING = [[126.7200, 35.0530], [126.7230, 35.0530], [126.7230, 35.0555], [126.7200, 35.0555], [126.7200, 35.0530]]
BOX = [[126.7210, 35.0540], [126.7215, 35.0540], [126.7215, 35.0545], [126.7210, 35.0545], [126.7210, 35.0540]]


def _fc(*features, **props):
    return {"type": "FeatureCollection", "properties": props, "features": list(features)}


def _feat(coords, **props):
    return {"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [coords]}}


def test_demo_map():
    m = load_map("demo")
    assert len(m.obstacles) >= 5
    assert m.takeoff and m.landing
    assert all(m.boundary.contains(o) for o in m.obstacles)
    assert 34.9 < m.takeoff[0] < 35.2 and 126.6 < m.takeoff[1] < 126.9


def test_geojson(tmp_path):
    path = tmp_path / "m.geojson"
    path.write_text(json.dumps(_fc(_feat(RING, role="boundary"), _feat(BOX, name="house"),
                                   takeoff=[35.0532, 126.7202], landing=[35.0552, 126.7228])))
    m = load_map(path)
    assert m.obstacle_names == ["house"]
    assert m.takeoff == (35.0532, 126.7202)
    assert m.obstacles[0].bounds == pytest.approx((126.7210, 35.0540, 126.7215, 35.0545))


KML = """<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2" xmlns:gx="http://www.google.com/kml/ext/2.2">
<Document><name>field.kml</name>
 <Style id="s"><PolyStyle><color>7f00ffff</color></PolyStyle></Style>
 <Folder><name>obstacles</name>
  <Placemark><name>boundary</name><Polygon><tessellate>1</tessellate><outerBoundaryIs><LinearRing>
   <coordinates>
    126.7200,35.0530,0 126.7230,35.0530,0 126.7230,35.0555,0 126.7200,35.0555,0 126.7200,35.0530,0
   </coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>
  <Placemark><name>barn</name><styleUrl>#s</styleUrl><Polygon><outerBoundaryIs><LinearRing>
   <coordinates>126.7210,35.0540,0 126.7215,35.0540,0 126.7215,35.0545,0 126.7210,35.0545,0 126.7210,35.0540,0 </coordinates>
  </LinearRing></outerBoundaryIs></Polygon></Placemark>
  <Placemark><name>pin</name><Point><coordinates>126.7201,35.0531,0</coordinates></Point></Placemark>
 </Folder></Document></kml>
"""


def test_kml_as_google_earth_saves_it(tmp_path):
    path = tmp_path / "field.kml"
    path.write_text(KML)
    m = load_map(path)
    assert m.obstacle_names == ["barn"]
    assert m.boundary.bounds == pytest.approx((126.7200, 35.0530, 126.7230, 35.0555))


@pytest.mark.parametrize(
    "doc, message",
    [
        ("{oops", "not valid JSON"),
        (json.dumps({"type": "Feature"}), "not a GeoJSON FeatureCollection"),
        (json.dumps(_fc(_feat(BOX))), "no boundary polygon"),
        (json.dumps(_fc(_feat(RING, role="boundary"),
                        _feat([[126.721, 35.054], [126.7215, 35.0545], [126.7215, 35.054], [126.721, 35.0545], [126.721, 35.054]], name="bow"))),
         "feature 1 \\(bow\\): invalid polygon: Self-intersection"),
        (json.dumps(_fc(_feat(RING, role="boundary"), {"type": "Feature", "properties": {},
                         "geometry": {"type": "Polygon", "coordinates": [[[1, 2], [3]]]}})),
         r"feature 1 \(obstacle 1\): polygon 0 ring 0 vertex 1: expected \[lon, lat\], got \[3\]"),
        # NaN in a ring's first vertex was a GEOSException: "internal error", exit 70
        (json.dumps(_fc(_feat([[float("nan"), 35.053], *RING[1:]], role="boundary"))),
         r"bad.geojson: feature 0 \(boundary\): polygon 0 ring 0 vertex 0: \[nan, 35.053\] is not a finite number"),
        (json.dumps(_fc(_feat(RING, role="boundary"), _feat([*BOX[:2], [126.7215, float("inf")], *BOX[3:]], name="mast"))),
         r"feature 1 \(mast\): polygon 0 ring 0 vertex 2: \[126.7215, inf\] is not a finite number"),
        (json.dumps(_fc(_feat(RING, role="boundary"), _feat([*BOX[:2], [126.7215, "35.05"], *BOX[3:]], name="mast"))),
         r"feature 1 \(mast\): polygon 0 ring 0 vertex 2: expected \[lon, lat\]"),
        (json.dumps(_fc(_feat([[35.053, 126.72], [35.053, 126.723], [35.055, 126.723], [35.053, 126.72]], role="boundary"))),
         "outside longitude/latitude range"),
    ],
)
def test_bad_geojson(tmp_path, doc, message):
    path = tmp_path / "bad.geojson"
    path.write_text(doc)
    with pytest.raises(PlanError, match=message):
        load_map(path)


def test_bad_kml_and_unknown_type(tmp_path):
    path = tmp_path / "bad.kml"
    path.write_text("<kml><Document>")
    with pytest.raises(PlanError, match="not valid KML"):
        load_map(path)
    path.write_text(KML.replace("126.7215,35.0540,0 126.7215,35.0545,0", "126.7215,35.0545,0 126.7215,35.0540,0"))
    with pytest.raises(PlanError, match="placemark 1 \\(barn\\): invalid polygon"):
        load_map(path)
    other = tmp_path / "m.shp"
    other.write_text("x")
    with pytest.raises(PlanError, match="unknown map type"):
        load_map(other)


def _synthetic_image(tmp_path, world: bool):
    """A 200 x 160 px map: grey ground, three yellow obstacles drawn on pixel edges."""
    w, h = 200, 160
    shapes = [
        [(20, 30), (60, 30), (60, 70), (20, 70)],  # (col, row) corners on pixel edges
        [(100, 20), (165, 30), (125, 85)],
        [(40, 100), (90, 100), (90, 110), (60, 110), (60, 140), (40, 140)],
    ]
    # a pixel is an obstacle when its centre is inside a shape (corners in pixel-edge
    # coordinates: pixel (row r, col c) covers [c, c+1] x [r, r+1])
    rows, cols = np.mgrid[0:h, 0:w]
    mask = np.zeros((h, w), dtype=bool)
    for s in shapes:
        mask |= shapely.contains_xy(Polygon(s), cols + 0.5, rows + 0.5)
    pixels = np.where(mask[..., None], np.array([255, 255, 0]), np.array([90, 110, 90])).astype(np.uint8)
    im = Image.fromarray(pixels)
    path = tmp_path / "map.png"
    im.save(path)
    # 0.5 m pixels near Naju, world file in degrees: pixel size in degrees
    dlon, dlat = 5.5e-6, -4.5e-6
    west, north = 126.72, 35.056
    if world:
        (tmp_path / "map.pgw").write_text(f"{dlon}\n0\n0\n{dlat}\n{west + dlon / 2}\n{north + dlat / 2}\n")
    return path, shapes, (dlon, dlat, west, north, w, h)


def test_image_extraction_recovers_polygons_within_a_pixel(tmp_path):
    path, shapes, (dlon, dlat, west, north, w, h) = _synthetic_image(tmp_path, world=True)
    m = load_image_map(path)
    assert len(m.obstacles) == len(shapes)
    # back to pixel (col, row) edge coordinates
    found = [Polygon(np.column_stack([(np.array(o.exterior.xy[0]) - west) / dlon,
                                      (np.array(o.exterior.xy[1]) - north) / dlat])) for o in m.obstacles]
    for s in shapes:
        truth = Polygon(s)
        best = min(found, key=lambda f: f.centroid.distance(truth.centroid))
        assert best.hausdorff_distance(truth) <= 1.0 + 1e-9
    assert m.boundary.bounds == pytest.approx((west, north + h * dlat, west + w * dlon, north), abs=1e-9)
    # the same with --bounds instead of a world file
    (tmp_path / "map.pgw").unlink()
    m2 = load_image_map(path, bounds=(north + h * dlat, west, north, west + w * dlon))
    for a, b in zip(sorted(m.obstacles, key=lambda p: p.centroid.x), sorted(m2.obstacles, key=lambda p: p.centroid.x), strict=True):
        assert a.hausdorff_distance(b) < 1e-9


def test_image_without_georeference(tmp_path):
    path, _, _ = _synthetic_image(tmp_path, world=False)
    with pytest.raises(PlanError, match="image without georeference"):
        load_map(path)
    with pytest.raises(PlanError, match="no pixels of colour #0000ff"):
        load_map(path, bounds=(35.0, 126.7, 35.01, 126.71), color="#0000ff", tolerance=10)
    (tmp_path / "junk.png").write_text("not an image")
    with pytest.raises(PlanError, match="not a readable PNG/JPEG"):
        load_map(tmp_path / "junk.png", bounds=(35.0, 126.7, 35.01, 126.71))


def test_world_file_in_a_projected_crs(tmp_path):
    from pyproj import Transformer

    path, shapes, (_, _, west, north, w, h) = _synthetic_image(tmp_path, world=False)
    to_utm = Transformer.from_crs("EPSG:4326", "EPSG:32652", always_xy=True)
    x0, y0 = to_utm.transform(west, north)
    (tmp_path / "map.pgw").write_text(f"0.5\n0\n0\n-0.5\n{x0 + 0.25}\n{y0 - 0.25}\n")
    m = load_map(path, crs="EPSG:32652")
    back = Transformer.from_crs("EPSG:32652", "EPSG:4326", always_xy=True)
    lon, lat = back.transform(x0 + 0.5 * w, y0 - 0.5 * h)
    assert m.boundary.exterior.coords[2] == pytest.approx((lon, lat), abs=1e-9)
    assert len(m.obstacles) == len(shapes)
    with pytest.raises(PlanError, match="unknown CRS"):
        load_map(path, crs="EPSG:999999")


def _png_header_only(path, width, height):
    """A PNG whose header says width x height, with no pixel data: costs nothing to make."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("width, height, says", [
    # 100 Mpx: was a MemoryError (about 95 bytes per pixel) after decoding
    (10000, 10000, r"huge.png: image of 10000 x 10000 = 100 Mpx is larger than the 50 Mpx limit"),
    # 225 Mpx: PIL's own DecompressionBombError, now the same one line
    (15000, 15000, r"huge.png: image of 225 Mpx is larger than the 50 Mpx limit"),
])
def test_an_image_too_large_is_refused_from_its_header(tmp_path, width, height, says):
    path = _png_header_only(tmp_path / "huge.png", width, height)
    with pytest.raises(PlanError, match=says):
        load_map(path, bounds=(35.0, 126.7, 35.01, 126.71))


def test_colour_mask_matches_the_float_distance():
    from planner.imagemap import MASK_ROWS, colour_mask

    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, size=(MASK_ROWS + 37, 20, 3), dtype=np.uint8)  # more than one block
    target = np.array([200.0, 180.0, 20.0])
    for tol in (0.0, 60.0, 150.5, 442.0):
        want = np.linalg.norm(rgb.astype(float) - target, axis=2) <= tol
        assert np.array_equal(colour_mask(rgb, target, tol), want)


def test_the_one_coordinate_parser():
    from planner.geo import NUMBER_LIST_PATTERN, parse_bounds, parse_latlon

    assert parse_latlon("-33.8568, 151.2153") == (-33.8568, 151.2153)
    assert parse_latlon("35,126,-420", with_alt=True) == (35.0, 126.0, -420.0)  # Dead Sea shore
    for text, with_alt, says in [
        ("35,126,1e9", True, "'35,126,1e9': altitude 1e+09 m is outside -500..10000 m"),
        ("nan,1", False, "'nan,1': expected LAT,LON in degrees"),
        ("1,2,3", False, "'1,2,3': expected LAT,LON in degrees"),
        ("90.5,0", False, "'90.5,0': latitude 90.5 is outside -90..90"),
        ("0,-180.5", False, "'0,-180.5': longitude -180.5 is outside -180..180"),
    ]:
        with pytest.raises(PlanError) as err:
            parse_latlon(text, with_alt=with_alt)
        assert str(err.value).startswith(says)
    with pytest.raises(PlanError, match=r"^takeoff 'x': expected LAT,LON"):
        parse_latlon("x", what="takeoff")
    assert parse_bounds("-12.1,-77.1,-12.0,-77.0") == (-12.1, -77.1, -12.0, -77.0)
    with pytest.raises(PlanError, match="south < north"):
        parse_bounds("1,2,0,3")
    # what argparse must take as a value, not an option
    assert all(NUMBER_LIST_PATTERN.match(v) for v in ("-33.86,151.2", "-1e-3,5", "-5", "-33.86,-70.5,20"))
    assert not any(NUMBER_LIST_PATTERN.match(v) for v in ("--from", "-x", "-1,b", "-"))
