"""Go / no-go before a flight and the point of no return during it (docs/decision.md).

- `usable`: the energy the pack can still deliver at a power, before its weakest cell
  reaches the voltage floor, with a lower bound at SOC - 3 sigma;
- `needed`: the energy a route or the rest of a mission needs, with an upper bound (the
  model's measured error and the wind);
- `go`: the verdict with a reserve policy; `plan_decisions` for `eepp plan`;
- `pnr`: the point of no return along the rest of a mission;
- `wind`: which wind is priced (the vehicle's WIND_COV, the power residual's, --wind);
  `wind_residual`: the wind fitted to the measured power over a window of steady flight.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from gcs.decision.go import DEFAULT_RESERVE_PCT, GoDecision, charged_pack, decide
from gcs.decision.needed import CALM, Wind, needed_for_path

if TYPE_CHECKING:
    from planner.plan import PlanResult
    from planner.profile import VehicleProfile
    from planner.route import Route

COMPARED = ("spp", "eepp")


def plan_decisions(result: PlanResult, profile: VehicleProfile, wind: Wind | None = None,
                   reserve_pct: float = DEFAULT_RESERVE_PCT) -> dict[str, GoDecision]:
    """Go / no-go of the planned SPP and EEPP missions (climb, route, landing), priced with
    the physics model whatever model planned them, for a charged pack of the profile's spec."""
    from battery.pack import PackSpec
    from planner.energy import PhysicsModel

    spec = PackSpec.from_profile_section(profile.pack)
    model = PhysicsModel(profile)
    cells = charged_pack(spec)
    out = {}
    for name in COMPARED:
        route: Route = getattr(result, name)
        needed = needed_for_path(model, route.xy, 0.0, route.alt_m, True, wind or CALM)
        out[name] = decide(needed, cells, spec, reserve_pct)
    return out


def plan_go_figures(decisions: dict[str, GoDecision], wind: Wind | None) -> dict[str, Any]:
    """`eepp plan --json` keys: per route `go`, `verdict`, `needed_upper_wh`, `usable_lower_wh`,
    `reserve_pct`, `go_reason`; at the top the same for the flown route (EEPP) and the wind."""
    per_route = {name: {"go": d.go, "verdict": d.verdict, "needed_upper_wh": d.needed.upper_wh,
                        "usable_lower_wh": d.usable.lower_wh, "reserve_pct": d.reserve_pct,
                        "reserve_wh": d.reserve_j / 3600.0, "margin_wh": d.margin_j / 3600.0,
                        "go_reason": d.reason} for name, d in decisions.items()}
    w = wind or CALM
    e = per_route["eepp"]
    return {"go": e["go"], "needed_upper_wh": e["needed_upper_wh"], "usable_lower_wh": e["usable_lower_wh"],
            "reserve_pct": e["reserve_pct"], "go_reason": e["go_reason"], "go_routes": per_route,
            "wind": {"speed_mps": w.speed_mps, "from_deg": w.from_deg}}
