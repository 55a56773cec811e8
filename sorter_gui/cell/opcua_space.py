"""The cell's OPC UA address space: one ``Cell`` object (modelled on OPC 40100 Machine Vision and
OPC 40010 Robotics where they fit, without their NodeSets), its variables typed, with engineering
units where they have one, and the publishing of each change as it happens."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from asyncua import Server, ua
from asyncua.common.node import Node

from sorter_gui.cell.remote import CELL_STATES, CellState, CellStatus

NAMESPACE = "urn:sorter-gui:cell"
UNECE = "http://www.opcfoundation.org/UA/units/un/cefact"
V = ua.VariantType


def _unit(code: str, symbol: str, description: str) -> ua.EUInformation:
    unit_id = 0
    for c in code:
        unit_id = (unit_id << 8) | ord(c)
    return ua.EUInformation(
        NamespaceUri=UNECE,
        UnitId=unit_id,
        DisplayName=ua.LocalizedText(symbol),
        Description=ua.LocalizedText(description),
    )


UNITS = {
    "mm": _unit("MMT", "mm", "millimetre"),
    "s": _unit("SEC", "s", "second"),
    "deg": _unit("DD", "°", "degree"),
    "fps": _unit("HTZ", "fps", "frames per second"),
}

# (path, type, initial value, unit, description): the variables, by their path under Cell
VARIABLES: tuple[tuple[str, V, Any, str | None, str], ...] = (
    (
        "State/CurrentState",
        V.String,
        str(CellState.IDLE),
        None,
        "Idle, Running, Paused, Stopped, Faulted, Interrupted",
    ),
    ("State/CurrentStateNumber", V.UInt32, 0, None, "the state's index in State/States"),
    ("State/Reason", V.String, "", None, "why the cell is in this state"),
    ("State/States", V.String, [str(s) for s in CELL_STATES], None, "the states, by number"),
    ("ControlMode", V.String, "Local", None, "Local or Remote: only Remote accepts starts"),
    ("Recipe", V.String, "", None, "the recipe selected last (empty: the config's)"),
    ("Recipes", V.String, [], None, "the recipes SelectRecipe knows"),
    ("Job/Id", V.Int32, 0, None, "the job's id in the records (0: none)"),
    ("Job/Started", V.DateTime, None, None, "when the job started"),
    ("Job/JobState", V.String, "idle", None, "the job's own state (capturing ... verifying)"),
    ("Job/PartsFound", V.Int32, 0, None, "parts seen by the first detection"),
    ("Job/PartsDone", V.Int32, 0, None, "picks verified gone"),
    ("Job/PartsFailed", V.Int32, 0, None, "picks refused or still there"),
    ("Job/PartsLeft", V.Int32, 0, None, "attempts of the round not made yet"),
    ("Job/SecondsPerPick", V.Double, 0.0, "s", "the arm's mean time per pick"),
    ("Job/PerPart", V.String, "{}", None, 'JSON: {"part": {"done": n, "failed": n}}'),
    ("Job/CurrentPick/TaskId", V.String, "", None, "the task being picked"),
    ("Job/CurrentPick/Part", V.String, "", None, "its part name"),
    ("Job/CurrentPick/X", V.Double, 0.0, "mm", "pick x on the table"),
    ("Job/CurrentPick/Y", V.Double, 0.0, "mm", "pick y on the table"),
    ("Job/CurrentPick/R", V.Double, 0.0, "deg", "gripper angle"),
    ("Job/CurrentPick/Status", V.String, "", None, "picking, done, missed, failed ..."),
    ("Detections/Round", V.Int32, 0, None, "the round of the last detection"),
    ("Detections/Count", V.Int32, 0, None, "parts the last detection found"),
    ("Detections/Results", V.String, "[]", None, "JSON list: id, part, direction, x, y (mm), r"),
    ("Arm/Connected", V.Boolean, False, None, "the arm's link is up"),
    ("Arm/EmergencyStop", V.Boolean, False, None, "the emergency stop is active"),
    ("Arm/Alarms", V.UInt32, [], None, "the arm's alarm codes"),
    ("Camera/Fps", V.Double, 0.0, "fps", "frames per second the cell takes"),
    ("Detector/Name", V.String, "", None, "the detector in use"),
    ("Detector/Model", V.String, "", None, "the detector and its model file"),
    ("Catalogue", V.String, [], None, "the part names the cell sorts"),
)


def variant(value: Any, vtype: V) -> ua.Variant:
    if isinstance(value, (list, tuple)):
        return ua.Variant(list(value), vtype, is_array=True)
    return ua.Variant(value, vtype)


@dataclass
class Space:
    server: Server
    ns: int
    cell: Node
    nodes: dict[str, Node] = field(default_factory=dict)
    types: dict[str, V] = field(default_factory=dict)
    values: dict[str, Any] = field(default_factory=dict)

    async def publish(self, path: str, value: Any) -> None:
        """Write ``path``'s value (subscribers get a data change) unless it is the same."""
        if self.values.get(path, object()) == value:
            return
        self.values[path] = value
        await self.server.write_attribute_value(
            self.nodes[path].nodeid, ua.DataValue(variant(value, self.types[path]))
        )

    async def publish_status(self, status: CellStatus) -> None:
        for path, value in (
            ("Arm/Connected", status.arm_connected),
            ("Arm/EmergencyStop", status.estopped),
            ("Arm/Alarms", list(status.alarms)),
            ("Camera/Fps", round(status.camera_fps, 2)),
            ("Detector/Name", status.detector),
            ("Detector/Model", status.model),
            ("Catalogue", list(status.catalogue)),
            ("Recipe", status.recipe),
        ):
            await self.publish(path, value)

    async def publish_state(self, state: str, reason: str) -> None:
        await self.publish("State/CurrentState", state)
        await self.publish("State/CurrentStateNumber", CELL_STATES.index(CellState(state)))
        await self.publish("State/Reason", reason)


async def build_space(server: Server) -> Space:
    ns = await server.register_namespace(NAMESPACE)
    cell = await server.nodes.objects.add_object(
        ua.NodeId("Cell", ns), ua.QualifiedName("Cell", ns)
    )
    space = Space(server, ns, cell)
    folders: dict[str, Node] = {"": cell}
    for path, vtype, value, unit, description in VARIABLES:
        parent_path, _, name = path.rpartition("/")
        parent = folders.get(parent_path)
        if parent is None:
            above, _, leaf = parent_path.rpartition("/")
            parent = await folders[above].add_object(
                ua.NodeId(f"Cell/{parent_path}", ns), ua.QualifiedName(leaf, ns)
            )
            folders[parent_path] = parent
        node = await parent.add_variable(
            ua.NodeId(f"Cell/{path}", ns), ua.QualifiedName(name, ns), variant(value, vtype)
        )
        await node.write_attribute(
            ua.AttributeIds.Description, ua.DataValue(ua.Variant(ua.LocalizedText(description)))
        )
        if unit is not None:
            eu = await node.add_property(
                ua.NodeId(f"Cell/{path}/EngineeringUnits", ns),
                ua.QualifiedName("EngineeringUnits", 0),
                ua.Variant(UNITS[unit], V.ExtensionObject),
            )
            await eu.set_read_only()
        space.nodes[path], space.types[path], space.values[path] = node, vtype, value
    return space


def detections_json(tasks: Any) -> str:
    return json.dumps(
        [
            {
                "id": t.id,
                "part": t.category_name,
                "direction": t.direction,
                "x_mm": round(float(t.pick[0]), 2),
                "y_mm": round(float(t.pick[1]), 2),
                "r_deg": round(float(t.r), 2),
            }
            for t in tasks
        ]
    )
