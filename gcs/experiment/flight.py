"""Fly one mission on a vehicle through the real link, recording every frame.

The app's parts, as `eepp fly` and the Fly screen use them: `gcs.live.driver.FlightDriver`
connects through `MavsdkLink`, uploads (read back and verified), arms, starts, follows the
mission to the disarm after landing, feeds the live estimator every event and records
every raw frame. This module only collects what an experiment keeps of the flight.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.errors import UserError
from gcs.link import events as ev
from gcs.live.driver import FlightDriver


@dataclass
class FlightLog:
    """What the ground station saw of one flight."""

    recording: Path
    url: str
    autopilot: str = ""
    summary: dict[str, Any] = field(default_factory=lambda: {"outcome": "not started"})
    messages: list[str] = field(default_factory=list)  # the vehicle's STATUSTEXTs
    modes: list[str] = field(default_factory=list)
    battery_notes: list[str] = field(default_factory=list)
    current_seen: bool = False

    @property
    def completed(self) -> bool:
        return self.summary.get("outcome") == "completed"


async def fly_mission(
    url: str,
    mission: Any,
    record_dir: Path,
    *,
    spec: Any,
    profile: Any = None,
    notes: dict[str, Any] | None = None,
    name: str = "flight",
) -> FlightLog:
    """Connect to `url`, fly `mission` to the end, record into `record_dir`.

    Raises UserError (with the vehicle's last words) when the flight does not complete."""
    log = FlightLog(Path(record_dir) / f"{name}.tlog", url)

    def keep(event: ev.TelemetryEvent) -> None:
        match event:
            case ev.Battery():
                log.current_seen |= event.current_a is not None
                if event.note and event.note not in log.battery_notes:
                    log.battery_notes.append(event.note)
            case ev.FlightMode(mode=mode):
                log.modes.append(mode)
            case ev.StatusText(text=text):
                log.messages.append(text)

    notes = dict(notes or {})
    driver = FlightDriver(profile=profile, spec=spec, record_dir=record_dir, record_name=name,
                          app_version="eepp experiment", connect_timeout_s=20.0, on_event=keep)
    try:
        info = await driver.connect(url)
        if driver.recording_path is not None:
            log.recording = driver.recording_path
        for key, value in notes.items():
            if key != "prediction":
                driver.note(key, value)
        log.autopilot = info.autopilot
        try:
            await driver.run(mission, notes.get("prediction"))
        finally:  # what was flown, also when a refusal or a lost link ended it
            log.summary = driver.summary()
            estimate = driver.state.estimate
            if estimate is not None:  # the estimator's two modes, as separate figures
                log.summary["estimator_mode"] = estimate.estimate.mode
                log.summary["current_mode"] = estimate.estimate.current_mode
    finally:
        await driver.close(log.summary)
    if not log.completed:
        raise UserError(
            f"flight did not complete ({log.summary['outcome']}): {'; '.join(log.messages[-3:])}"
        )
    return log
