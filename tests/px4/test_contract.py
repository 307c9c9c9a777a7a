"""One contract, every `VehicleLink`: a recording (ReplayLink), the built-in vehicle and PX4
SITL (MavsdkLink). Events flow and end on close, a second close is safe, a refusal raises
`CommandRefused` with a reason, unknown parameters are left out, and a closed link refuses
with `LinkError`.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from gcs.link import CommandRefused, LinkError, VehicleLink
from gcs.link import events as ev
from gcs.link.mavsdk_link import MavsdkLink
from gcs.link.replay import ReplayLink
from gcs.recorder import Recorder
from tests.px4.conftest import SPEED
from tests.px4_sitl import BOOTED, Px4Sitl
from tests.vehicle import running_vehicle

HOME = "35.0536,126.7203,0"


async def contract(link: VehicleLink, url: str) -> None:
    await link.connect(url, timeout_s=30)
    stream = link.events()
    first = await asyncio.wait_for(anext(stream), 30)
    assert isinstance(first, ev.TelemetryEvent)
    params = await link.read_parameters(["NAV_ACC_RAD", "NO_SUCH_PARAM"])
    assert "NO_SUCH_PARAM" not in params and all(isinstance(v, float) for v in params.values())
    with pytest.raises(CommandRefused) as refused:
        await link.arm()
    assert refused.value.result and refused.value.status_text, refused.value
    await link.close()
    after = 0
    async with asyncio.timeout(30):  # the stream ends (after what was queued), never hangs
        async for _event in stream:
            after += 1
    await link.close()  # a second close is safe
    with pytest.raises(LinkError):
        await link.arm()


@contextmanager
def _builtin() -> Iterator[str]:
    # a nearly empty pack: the built-in vehicle refuses to arm, as PX4's commander would
    with running_vehicle(speed=5, home=HOME, initial_soc=0.05) as v:
        yield v.url


@contextmanager
def _replay(tmp_path: Path) -> Iterator[str]:
    """A short recording of the built-in vehicle, made through the live link and recorder."""
    rec = Recorder.open(tmp_path, name="contract")

    async def record(url: str) -> None:
        link = MavsdkLink()
        link.add_frame_listener(rec.write_frame)
        try:
            await link.connect(url, timeout_s=30)
            await link.read_parameters(["NAV_ACC_RAD"])  # its PARAM_VALUE goes into the tlog
            await asyncio.sleep(3.0)
        finally:
            await link.close()

    with running_vehicle(speed=5, home=HOME) as v:
        asyncio.run(asyncio.wait_for(record(v.url), 90))
    rec.close()
    yield str(rec.tlog_path)


@contextmanager
def _px4(launcher: Path) -> Iterator[str]:
    with Px4Sitl(launcher=launcher, speed=SPEED, params={"COM_ARMABLE": 0}, ready_line=BOOTED) as sitl:
        yield sitl.url


@pytest.mark.parametrize("kind", ["replay", "builtin", pytest.param("px4", marks=pytest.mark.px4)])
def test_every_vehicle_link_keeps_the_contract(kind: str, tmp_path: Path, request: pytest.FixtureRequest) -> None:
    if kind == "replay":
        source, link = _replay(tmp_path), ReplayLink(tmp_path / "contract.tlog", speed=1.0)
    elif kind == "builtin":
        source, link = _builtin(), MavsdkLink()
    else:
        source, link = _px4(request.getfixturevalue("px4_launcher")), MavsdkLink()
    with source as url:
        asyncio.run(asyncio.wait_for(contract(link, url), 120))
    if kind == "replay":  # what the session read is in the recording
        async def recorded() -> dict[str, float]:
            return await ReplayLink(url).read_parameters(["NAV_ACC_RAD"])

        assert list(asyncio.run(recorded())) == ["NAV_ACC_RAD"]
