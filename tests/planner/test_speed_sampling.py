"""planner.speed's samples of a profile flown PX4's way: a phase of a few 1e-15 s (the demo's
visibility path has one) must not repeat a sample time, or the SOC step refuses the trace."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.profile import load_profile
from planner.px4 import PX4_DEFAULTS, profile_from_px4
from planner.speed import Phase, speed_profile

XY = np.array([[0.0, 0.0], [120.0, 0.0], [120.0, 90.0], [300.0, 140.0]])


def _px4_profile():
    flight = profile_from_px4(dict(PX4_DEFAULTS), load_profile())[0].flight
    return speed_profile(XY, flight)


def test_a_femtosecond_phase_leaves_the_sample_times_strictly_increasing():
    profile = _px4_profile()
    assert profile.phases is not None
    # after the first few phases t0 is tens of seconds: t0 + 1.5e-15 rounds to t0
    k = len(profile.phases) // 2
    assert sum(ph.duration_s for ph in profile.phases[:k]) > 10.0
    tiny = Phase("cruise", 5.0, 5.0, 3e-15, 1.5e-14)
    with_tiny = replace(profile, phases=[*profile.phases[:k], tiny, *profile.phases[k:]])
    s = with_tiny.sample(0.1)
    assert np.all(np.diff(s["t_s"]) > 0)
    # nothing else moves: the same samples as without the phase, up to its time and length
    plain = profile.sample(0.1)
    for key in ("t_s", "s_m", "v_mps", "a_mps2"):
        np.testing.assert_allclose(s[key], plain[key], rtol=0, atol=1e-12)
    assert s["t_s"][-1] == with_tiny.duration_s


def test_the_samples_end_at_the_profile_s_time_on_the_goal_s_acceptance_circle():
    profile = _px4_profile()
    assert profile.flight is not None
    s = profile.sample(0.1)
    assert np.all(np.diff(s["t_s"]) > 0) and np.all(np.diff(s["s_m"]) >= 0)
    assert abs(s["t_s"][-1] - profile.duration_s) < 1e-9
    # PX4 flies to the acceptance circle; the landing takes over from there
    short_m = profile.distance_m - s["s_m"][-1]
    assert abs(short_m - profile.flight.acceptance_radius_m) < 1e-6
