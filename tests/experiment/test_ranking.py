"""The random-map study with the default method: three routes per map (default SPP, default
EEPP, the paper's EEPP) flown in the same repeats, the ranking and the method comparison
judged against the flight noise.

The flying test is small (2 maps, repeat 1): every flight is a real MAVLink session with the
built-in vehicle; the figures it reports are checked against the flights it recorded.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import pickle

import pytest

from gcs.cli import main
from gcs.experiment.ranking import PAPER_EEPP, _paired, mean_noise_pct, pooled_run_sd
from gcs.experiment.results import FlightResult
from gcs.experiment.runner import conditions
from gcs.experiment.workers import NOT_FLOWN


def test_pooled_run_sd_is_the_within_map_spread():
    # map A: 1, 3 (mean 2); map B: 2, 2, 5 (mean 3); map C one run: no degree of freedom
    squares = (1 + 1) + (1 + 1 + 4)
    assert pooled_run_sd([[1.0, 3.0], [2.0, 2.0, 5.0], [7.0]]) == pytest.approx(math.sqrt(squares / 3))
    # a map's offset is not noise: shifting one map's runs leaves the pooled sd alone
    assert pooled_run_sd([[11.0, 13.0], [2.0, 2.0, 5.0]]) == pytest.approx(math.sqrt(squares / 3))
    assert math.isnan(pooled_run_sd([[1.0], [2.0], []]))


def test_noise_of_a_mean_shrinks_with_the_repeats():
    assert mean_noise_pct(2.0, 4, scatter_pct=9.0) == pytest.approx(1.0)
    assert mean_noise_pct(2.0, 1, scatter_pct=9.0) == pytest.approx(2.0)
    # nothing measured (one repeat per map): two flights, each off by the scatter
    assert mean_noise_pct(math.nan, 1, scatter_pct=3.0) == pytest.approx(3.0 * math.sqrt(2.0))


def _flight(route: str, repeat: int, energy: float, ok: bool = True) -> FlightResult:
    return FlightResult(route, repeat, 1000 + repeat, 2.0, 10.0 * repeat, "", ok=ok, energy_wh=energy)


def test_pairs_are_the_repeats_both_routes_flew():
    flights = [_flight("spp", 0, 5.0), _flight("eepp", 0, 4.0), _flight("spp", 1, 5.1),
               _flight("eepp", 1, math.nan, ok=False), _flight("spp", 2, 5.2), _flight("eepp", 2, 4.2)]
    pairs = _paired(flights, "spp", "eepp")
    assert [(a.repeat, b.repeat) for a, b in pairs] == [(0, 0), (2, 2)]
    assert all(a.route == "spp" and b.route == "eepp" for a, b in pairs)


@pytest.mark.slow
def test_a_random_map_three_routes(tmp_path):
    out, flights_dir = tmp_path / "report", tmp_path / "flights"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["experiment", "--random-maps", "1", "--repeat", "1", "--method", "optimal",
                     "--speed", "30", "--jobs", "1", "--wind", "2", "--out", str(out),
                     "--flights", str(flights_dir), "--json"])
    s = json.loads(buf.getvalue().strip().splitlines()[-1])
    with open(flights_dir / "ranking.pickle", "rb") as fh:
        result = pickle.load(fh)
    assert code == 0, [f.error for f in result.flights if not f.ok]
    assert s["method"] == "optimal" and s["repeat"] == 1
    decided = [m for m in s["map_list"] if m["status"] in ("confirmed", "not confirmed")]
    assert len(decided) == 1
    routes_flown = sorted(f.route for f in result.flights)
    n_paper = sum(m["method_status"] != "same route" for m in decided)
    assert routes_flown == sorted(["spp", "eepp"] + [PAPER_EEPP] * n_paper)
    by_seed: dict[int, list[FlightResult]] = {}
    for f in result.flights:
        by_seed.setdefault(f.seed, []).append(f)
    for m in decided:
        # every route of a map's repeat flew the same vehicle seed and wind (--seed 1 + map seed)
        mine = by_seed[conditions(0, 1 + m["seed"])[0]]
        assert len({f.wind_dir_deg for f in mine}) == 1 and len(mine) in (2, 3)
        energy = {f.route: f.energy_wh for f in mine}
        assert m["flown_spp_wh"] == pytest.approx(energy["spp"])
        assert m["flown_eepp_wh"] == pytest.approx(energy["eepp"])
        assert m["status"] == ("confirmed" if energy["eepp"] < energy["spp"] else "not confirmed")
        assert m["flown_saving_pct"] == pytest.approx(100 * (energy["spp"] - energy["eepp"]) / energy["spp"])
        # one repeat: the noise is not measured but taken from the prediction scatter
        assert m["saving_noise_pct"] == pytest.approx(math.sqrt(2) * s["prediction_scatter_pct"])
        if m["method_status"] != "same route":
            assert m["method_status"] == ("default lower" if energy["eepp"] < energy[PAPER_EEPP]
                                          else "default not lower")
    assert s["saving_run_sd_pct"] is None  # one repeat: nothing measured (JSON null)
    report = (out / "ranking.md").read_text()
    assert "optimal** method" in report and "The default EEPP against the paper's EEPP" in report
    assert (out / "ranking.png").stat().st_size > 10_000
    assert s["method_comparison"]["decided_maps"] == n_paper


def test_a_passed_time_limit_flies_nothing_and_says_so(tmp_path, capsys):
    code = main(["experiment", "--random-maps", "2", "--repeat", "1", "--time-limit", "1e-9",
                 "--out", str(tmp_path / "r"), "--flights", str(tmp_path / "f"), "--json"])
    s = json.loads(capsys.readouterr().out)
    assert code == 1  # not every flight flew
    assert {m["status"] for m in s["map_list"]} == {"not flown"}
    assert {m["method_reason"] for m in s["map_list"]} <= {NOT_FLOWN, "the default EEPP is the paper's EEPP path"}
    assert not list((tmp_path / "f").glob("map*"))  # no vehicle was started
