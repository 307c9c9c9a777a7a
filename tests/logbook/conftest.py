"""Logs for the logbook tests, written once per session (real .tlog files, pymavlink frames,
the battery plant `battery.pack.Pack` of one ageing pack)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.logbook.fleet import distinct_flights, fading_pack

FADE_PER_FLIGHT = 0.001  # the target: 0.1 % of capacity a flight
FADE_FLIGHTS = 50
FLAG_FADE_PER_FLIGHT = 0.01  # fast enough to cross 80 % within the test's flights
FLAG_FLIGHTS = 30


@pytest.fixture(scope="session")
def fade_logs(tmp_path_factory) -> list[tuple[Path, float]]:
    """50 flights of pack 7, capacity -0.1 % a flight, with the true capacity of each."""
    return fading_pack(tmp_path_factory.mktemp("fade"), FADE_FLIGHTS, FADE_PER_FLIGHT)


@pytest.fixture(scope="session")
def flag_logs(tmp_path_factory) -> list[tuple[Path, float]]:
    """30 flights of pack 3, capacity -1 % a flight (lighter load: the worn pack must not
    run flat)."""
    return fading_pack(tmp_path_factory.mktemp("flag"), FLAG_FLIGHTS, FLAG_FADE_PER_FLIGHT,
                       pack_seed=3, first_seed=500, current_scale=0.8)


@pytest.fixture(scope="session")
def hundred_logs(tmp_path_factory) -> Path:
    """100 different one-minute flights in one folder."""
    folder = tmp_path_factory.mktemp("hundred")
    distinct_flights(folder, 100, duration_s=60.0, seed=1000)
    return folder


@pytest.fixture(scope="session")
def few_logs(tmp_path_factory) -> list[Path]:
    return distinct_flights(tmp_path_factory.mktemp("few"), 6, duration_s=90.0, seed=2000)
