"""Remote control that stays safe: refusals, bad arguments, stop and e-stop, a lost client."""

from __future__ import annotations

import asyncio

import pytest
from asyncua import ua
from asyncua.ua.uaerrors import BadUserAccessDenied
from opcua_client import PASSWORDS, connect

from sorter_gui.cell.opcua_server import OpcuaError, OpcuaServer
from sorter_gui.cell.remote import ControlMode

DENIED = ua.StatusCodes.BadUserAccessDenied


def test_local_mode_refuses_starts_but_not_stop(server, cell):
    async def scenario():
        async with connect(server.endpoint, "plc", PASSWORDS["plc"]) as c:
            status, text = await c.start()
            assert status.value == DENIED and "Local mode" in text
            for method in ("Pause", "Resume", "ResetFault"):
                assert (await c.call(method))[0].value == DENIED
            status, text = await c.call("Stop")
            assert status.is_good(), text
            assert await c.read("State/CurrentState") == "Idle"

    asyncio.run(scenario())
    assert cell.job is None


def test_a_viewer_and_an_anonymous_session_cannot_start(server, cell):
    cell.tracker.set_mode(ControlMode.REMOTE, "test")

    async def scenario():
        async with connect(server.endpoint, "mes", PASSWORDS["mes"]) as c:
            status, text = await c.start()
            assert status.value == DENIED and "no right" in text
            assert (await c.call("SelectRecipe", ua.Variant("a", ua.VariantType.String)))[
                0
            ].value == DENIED
            assert (await c.call("EmergencyStop"))[0].is_good()  # always accepted
            assert (await c.read("State/CurrentState")) == "Faulted"
        async with connect(server.endpoint) as c:
            assert (await c.start())[0].value == DENIED
            assert (await c.call("ResetFault"))[0].value == DENIED
            assert await c.read("Arm/EmergencyStop") in (True, False)  # reading is fine
            with pytest.raises(BadUserAccessDenied):
                await c.node("State/Reason").write_value(
                    ua.Variant("hacked", ua.VariantType.String)
                )
            assert await c.read("State/Reason") != "hacked"

    asyncio.run(scenario())
    assert cell.job is None


def test_bad_arguments_get_a_bad_status_and_change_nothing(server, cell):
    cell.tracker.set_mode(ControlMode.REMOTE, "test")

    async def scenario():
        async with connect(server.endpoint, "eng", PASSWORDS["eng"]) as c:
            status, text = await c.call(
                "Start", ua.Variant("1", ua.VariantType.String), ua.Variant(0, ua.VariantType.Int32)
            )
            assert status.value == ua.StatusCodes.BadTypeMismatch and "ResumeJob" in text
            status, text = await c.start(retries=99)
            assert status.value == ua.StatusCodes.BadOutOfRange and "MaxRetries" in text
            status, _ = await c.start(resume=-3)
            assert status.value == ua.StatusCodes.BadOutOfRange
            status, _ = await c.call("Start")
            assert status.value == ua.StatusCodes.BadArgumentsMissing
            status, text = await c.start(resume=12345)
            assert status.value == ua.StatusCodes.BadInvalidState and "no job 12345" in text
            status, text = await c.call(
                "SelectRecipe", ua.Variant("../etc/passwd", ua.VariantType.String)
            )
            assert status.value == ua.StatusCodes.BadInvalidState and "not a recipe name" in text
            assert await c.read("State/CurrentState") == "Idle"

    asyncio.run(scenario())
    assert cell.job is None


def test_stop_and_an_emergency_stop_mid_pick_then_reset(server, cell):
    cell.tracker.set_mode(ControlMode.REMOTE, "test")

    async def scenario():
        async with connect(server.endpoint, "plc", PASSWORDS["plc"]) as c:
            assert (await c.start())[0].is_good()
            await c.wait_for("Job/CurrentPick/Status", "picking")
            assert (await c.call("Stop"))[0].is_good()
            await c.wait_for("State/CurrentState", "Stopped")
            status, text = await c.start()
            assert status.is_good(), text
            await c.wait_for("Job/CurrentPick/Status", "picking")
            status, text = await c.call("EmergencyStop")
            assert status.is_good() and "arm is stopped" in text
            assert await c.read("State/CurrentState") == "Faulted"
            await c.wait_for("Arm/EmergencyStop", True)
            await c.wait_for("Job/JobState", "stopped")
            assert await c.read("State/CurrentState") == "Faulted"  # until ResetFault
            status, text = await c.start()
            assert status.value == ua.StatusCodes.BadInvalidState and "emergency stop" in text
            assert (await c.call("ResetFault"))[0].is_good()
            assert await c.read("State/CurrentState") == "Idle"
            await c.wait_for("Arm/EmergencyStop", False)

    asyncio.run(scenario())


def test_a_client_dropped_mid_job_leaves_the_job_running(server, cell):
    cell.tracker.set_mode(ControlMode.REMOTE, "test")

    async def start_and_drop():
        async with connect(server.endpoint, "plc", PASSWORDS["plc"]) as c:
            assert (await c.start())[0].is_good()
            await c.wait_for("Job/CurrentPick/Status", "picking")
        # the client is gone (its session closed)

    asyncio.run(start_and_drop())
    assert cell.running
    assert cell.wait(120.0)
    assert cell.summary["state"] == "done" and cell.summary["parts_left"] == 0


def test_the_server_stopping_mid_job_leaves_the_job_running(opcua_config, cell, users):
    cell.tracker.set_mode(ControlMode.REMOTE, "test")
    server = OpcuaServer(opcua_config, cell, users)
    server.start()

    async def start():
        async with connect(server.endpoint, "plc", PASSWORDS["plc"]) as c:
            assert (await c.start())[0].is_good()
            await c.wait_for("Job/CurrentPick/Status", "picking")

    asyncio.run(start())
    server.stop()  # may outlast the short simulated job: what counts is how the job ended
    assert cell.wait(120.0)
    assert cell.summary["state"] == "done" and cell.summary["parts_left"] == 0


def test_a_taken_port_is_one_line_naming_it(server, cell, users):
    second = OpcuaServer(server.config, cell, users)
    with pytest.raises(OpcuaError) as err:
        second.start()
    text = str(err.value)
    assert "\n" not in text and "opcua.endpoint" in text and "is taken" in text
    assert server.config.endpoint.split(":")[-1].split("/")[0] in text


def test_select_recipe_by_an_engineer_only(server, cell, tmp_path):
    from sorter_gui.config import save_toml

    cell.tracker.set_mode(ControlMode.REMOTE, "test")
    recipes = tmp_path / "recipes"
    recipes.mkdir()
    base = cell.parts.config
    save_toml(
        recipes / "careful.toml",
        base.model_copy(update={"job": base.job.model_copy(update={"max_retries": 5})}),
    )
    save_toml(
        recipes / "other_arm.toml",
        base.model_copy(update={"arm": base.arm.model_copy(update={"speed_mm_s": 10.0})}),
    )

    def name(text: str) -> ua.Variant:
        return ua.Variant(text, ua.VariantType.String)

    async def scenario():
        async with connect(server.endpoint, "plc", PASSWORDS["plc"]) as c:
            assert (await c.call("SelectRecipe", name("careful")))[0].value == DENIED
        async with connect(server.endpoint, "eng", PASSWORDS["eng"]) as c:
            status, text = await c.call("SelectRecipe", name("other_arm"))
            assert status.value == ua.StatusCodes.BadInvalidState and "changes arm" in text
            status, text = await c.call("SelectRecipe", name("nothing"))
            assert status.value == ua.StatusCodes.BadInvalidState and "careful" in text
            status, text = await c.call("SelectRecipe", name("careful"))
            assert status.is_good(), text
            await c.wait_for("Recipe", "careful")

    asyncio.run(scenario())
    assert cell.parts.config.job.max_retries == 5 and cell.parts.config.arm == base.arm


class DetectorThatFailsOnce:
    """The cell's detector, failing its first detection (a fault injector, as a broken model
    file or a driver error would)."""

    def __init__(self, detector) -> None:
        self._detector = detector
        self.failed = False

    def __getattr__(self, name):
        return getattr(self._detector, name)

    def detect(self, frame):
        if not self.failed:
            self.failed = True
            raise OSError("the detector's model file could not be read")
        return self._detector.detect(frame)


def test_a_fault_and_its_reset(server, cell):
    cell.tracker.set_mode(ControlMode.REMOTE, "test")
    cell.parts.detector = DetectorThatFailsOnce(cell.parts.detector)

    async def scenario():
        async with connect(server.endpoint, "plc", PASSWORDS["plc"]) as c:
            assert (await c.start())[0].is_good()
            await c.wait_for("State/CurrentState", "Faulted")
            assert "model file could not be read" in await c.read("State/Reason")
            status, text = await c.call("ResetFault")
            assert status.is_good(), text
            assert await c.read("State/CurrentState") == "Idle"
            assert (await c.start())[0].is_good()
            await c.wait_for("Job/JobState", "done")
            assert await c.read("State/CurrentState") == "Idle"

    asyncio.run(scenario())
    assert cell.wait(60.0)  # the job's thread hands its summary over after the last event
    assert cell.summary["state"] == "done" and cell.summary["parts_left"] == 0
