"""The vehicle's own clock, recovered from MAVLink messages that carry `time_boot_ms`.

BATTERY_STATUS and SYS_STATUS carry no timestamp, and the built-in vehicle may run faster
than real time, so arrival time on the ground is the wrong clock for the battery filter.
Every frame is stamped with the most recent vehicle time seen (from ATTITUDE,
GLOBAL_POSITION_INT, SYSTEM_TIME, ...), advanced by the wall time since then scaled by the
observed vehicle/wall rate. The advance is capped at the usual spacing of the timestamped
messages: at a speed-up of 100x, 20 ms of scheduling delay on the ground would otherwise
be read as 2 s of flight. A reboot of the vehicle (time going back) restarts the clock.
"""

from __future__ import annotations

from dataclasses import dataclass

# Messages whose `time_boot_ms` is the vehicle's monotonic boot clock.
TIMESTAMPED_TYPES = frozenset(
    {
        "ATTITUDE",
        "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED",
        "SYSTEM_TIME",
        "ATTITUDE_QUATERNION",
        "SCALED_PRESSURE",
        "HIGHRES_IMU",
    }
)


@dataclass
class VehicleClock:
    """Maps wall-clock arrival times to vehicle seconds since boot."""

    _vehicle_s: float | None = None
    _wall_s: float | None = None
    _rate: float = 1.0  # vehicle seconds per wall second
    _origin: tuple[float, float] | None = None  # (wall_s, vehicle_s) of the first stamp since boot
    _spacing_s: float = 0.1  # running mean of the vehicle-time step between stamps
    reboots: int = 0

    def observe(self, time_boot_ms: int, wall_s: float) -> None:
        """Take a `time_boot_ms` that arrived at `wall_s` (seconds, any epoch)."""
        vehicle_s = time_boot_ms / 1000.0
        if self._vehicle_s is not None and vehicle_s + 1.0 < self._vehicle_s:
            self.reboots += 1
            self._origin = self._vehicle_s = None
        if self._origin is None:
            self._origin = (wall_s, vehicle_s)
        else:
            wall_span = wall_s - self._origin[0]
            if wall_span > 0.5:
                self._rate = max(1e-3, (vehicle_s - self._origin[1]) / wall_span)
        if self._vehicle_s is not None and 0.0 < vehicle_s - self._vehicle_s < 5.0:
            self._spacing_s += 0.05 * (vehicle_s - self._vehicle_s - self._spacing_s)
        self._vehicle_s, self._wall_s = max(vehicle_s, self._vehicle_s or 0.0), wall_s

    @property
    def synced(self) -> bool:
        return self._vehicle_s is not None

    @property
    def rate(self) -> float:
        """Observed vehicle seconds per wall second (the simulation speed factor)."""
        return self._rate

    def now(self, wall_s: float) -> float | None:
        """Vehicle time at wall time `wall_s`, or None before any timestamped message."""
        if self._vehicle_s is None or self._wall_s is None:
            return None
        advance = max(0.0, wall_s - self._wall_s) * self._rate
        return self._vehicle_s + min(advance, 2.0 * self._spacing_s)
