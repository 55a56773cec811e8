"""A whole simulated job driven over OPC UA by a real client."""

from __future__ import annotations

import asyncio
import json

from asyncua import ua
from opcua_client import PASSWORDS, connect, subscribe

from sorter_gui.cell.remote import ControlMode


def test_browse_read_and_a_whole_job(server, cell):
    cell.tracker.set_mode(ControlMode.REMOTE, "the test's window")

    async def scenario():
        async with connect(server.endpoint, "plc", PASSWORDS["plc"]) as c:
            children = {
                (await n.read_browse_name()).Name
                for n in await c.client.get_node(ua.NodeId("Cell", c.ns)).get_children()
            }
            assert {
                "State",
                "Job",
                "Arm",
                "Camera",
                "Detector",
                "Catalogue",
                "Start",
                "EmergencyStop",
            } <= children
            assert await c.read("State/CurrentState") == "Idle"
            assert await c.read("ControlMode") == "Remote"
            assert set(await c.read("Catalogue")) == {"stabilivolt", "drcode", "inductance"}
            for path, unit in (
                ("Job/CurrentPick/X", "mm"),
                ("Job/SecondsPerPick", "s"),
                ("Camera/Fps", "fps"),
            ):
                eu = await c.node(path).get_child("0:EngineeringUnits")
                assert (await eu.read_value()).DisplayName.Text == unit
                assert await c.node(path).read_data_type_as_variant_type() == ua.VariantType.Double
            changes = await subscribe(c, ["State/CurrentState", "Job/PartsDone"], events=True)
            status, text = await c.start()
            assert status.is_good(), text
            assert "plc" in text
            await c.wait_for("State/CurrentState", "Running")
            status, text = await c.call("Pause")
            assert status.is_good(), text
            await c.wait_for("State/CurrentState", "Paused")
            status, text = await c.call("Resume")
            assert status.is_good(), text
            await c.wait_for("State/CurrentState", "Idle")
            done = await c.read("Job/PartsDone")
            assert done >= 4 and await c.read("Job/PartsFailed") == 0
            assert sum(v["done"] for v in json.loads(await c.read("Job/PerPart")).values()) == done
            while "events" not in changes.seen:
                await asyncio.wait_for(changes.changed.wait(), 10)
                changes.changed.clear()
            summary = json.loads(changes.seen["events"][-1].Summary)
            assert summary["state"] == "done" and summary["parts_left"] == 0
            assert summary["job_id"] == await c.read("Job/Id") > 0
            assert "Running" in changes.seen["State/CurrentState"]
            assert changes.seen["Job/PartsDone"][-1] == done

    asyncio.run(scenario())
