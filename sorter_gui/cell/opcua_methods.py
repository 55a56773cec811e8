"""The ``Cell`` object's OPC UA methods: each checks its arguments (a wrong type or an
out-of-range value is a Bad status and changes nothing), asks the cell as the session's user,
and answers a status code plus a text (its one output argument)."""

from __future__ import annotations

import asyncio
import contextvars
import logging
from collections.abc import Callable
from typing import Any

from asyncua import ua
from asyncua.crypto.permission_rules import PermissionRuleset, User, UserRole

from sorter_gui.cell.remote import Caller, Command, Refused, RemoteCell, RemoteRole, StartOptions

log = logging.getLogger(__name__)
V = ua.VariantType

# the session's user of the request being served (set by the ruleset, read by the method)
current_user: contextvars.ContextVar[User | None] = contextvars.ContextVar(
    "opcua_user", default=None
)

_READ_ONLY_DENIED = {
    ua.NodeId(i)
    for i in (
        ua.ObjectIds.WriteRequest_Encoding_DefaultBinary,
        ua.ObjectIds.AddNodesRequest_Encoding_DefaultBinary,
        ua.ObjectIds.DeleteNodesRequest_Encoding_DefaultBinary,
        ua.ObjectIds.AddReferencesRequest_Encoding_DefaultBinary,
        ua.ObjectIds.DeleteReferencesRequest_Encoding_DefaultBinary,
        ua.ObjectIds.RegisterServerRequest_Encoding_DefaultBinary,
        ua.ObjectIds.RegisterServer2Request_Encoding_DefaultBinary,
    )
}


class CellRuleset(PermissionRuleset):
    """Nobody writes or changes the address space (the cell is changed by its methods only);
    each request's user is kept for the method it calls."""

    def check_validity(self, user: Any, action_type: ua.NodeId, body: Any) -> bool:
        current_user.set(user)
        if action_type in _READ_ONLY_DENIED:
            log.warning("OPC UA: %s refused for %s", _request_name(action_type), _who(user))
            return False
        return True


def _request_name(action: ua.NodeId) -> str:
    return (
        "write"
        if action.Identifier == ua.ObjectIds.WriteRequest_Encoding_DefaultBinary
        else ("changing the address space")
    )


def _who(user: Any) -> str:
    name = getattr(user, "name", None)
    return f"user {name}" if name else "an anonymous session"


def caller_of(user: User | None, roles: dict[str, RemoteRole]) -> Caller:
    if user is None or user.role is UserRole.Anonymous or not user.name:
        return Caller(None, None)
    return Caller(user.name, roles.get(user.name))


# name -> (input arguments (name, type, description, check), description)
Check = Callable[[Any], str | None]


def _between(lo: int, hi: int) -> Check:
    return lambda v: None if lo <= v <= hi else f"expected {lo}..{hi} (got {v})"


def _recipe_name(v: str) -> str | None:
    return (
        None if 0 < len(v) <= 64 else f"expected a recipe name of 1 to 64 characters (got {len(v)})"
    )


ARGUMENTS: dict[Command, tuple[tuple[str, V, str, Check], ...]] = {
    Command.START: (
        (
            "ResumeJob",
            V.Int32,
            "0: a new job; N: continue unfinished job N",
            _between(0, 2**31 - 1),
        ),
        ("MaxRetries", V.Int32, "-1: the config's; 0..10: retry rounds", _between(-1, 10)),
    ),
    Command.SELECT_RECIPE: (
        ("Name", V.String, "the recipe (NAME.toml in the recipes folder)", _recipe_name),
    ),
}
DESCRIPTIONS = {
    Command.START: "Start a sorting job (Remote mode, operator or engineer)",
    Command.PAUSE: "Pause the job after the current pick",
    Command.RESUME: "Resume a paused job",
    Command.STOP: "Stop the job after the current pick (always accepted)",
    Command.EMERGENCY_STOP: "Stop the arm now (always accepted)",
    Command.RESET_FAULT: "Acknowledge an emergency stop or a fault: the cell is idle again",
    Command.SELECT_RECIPE: "Select a named cell config for the next job (engineer)",
}


def _result(
    status: int, text: str, n_inputs: int = 0, bad: int | None = None
) -> ua.CallMethodResult:
    res = ua.CallMethodResult()
    res.StatusCode = ua.StatusCode(status)
    res.OutputArguments = [ua.Variant(text, V.String)]
    res.InputArgumentResults = [
        ua.StatusCode(status if i == bad else ua.StatusCodes.Good) for i in range(n_inputs)
    ]
    return res


def check_arguments(
    command: Command, args: tuple[Any, ...]
) -> tuple[list[Any], ua.CallMethodResult | None]:
    spec = ARGUMENTS.get(command, ())
    if len(args) != len(spec):
        status = (
            ua.StatusCodes.BadArgumentsMissing
            if len(args) < len(spec)
            else ua.StatusCodes.BadTooManyArguments
        )
        names = ", ".join(f"{n} ({t.name})" for n, t, _d, _c in spec) or "none"
        return [], _result(status, f"{command}: expected the arguments {names}", len(args))
    values = []
    for i, ((name, vtype, _d, check), arg) in enumerate(zip(spec, args, strict=True)):
        if not isinstance(arg, ua.Variant) or arg.VariantType is not vtype or arg.is_array:
            got = arg.VariantType.name if isinstance(arg, ua.Variant) else type(arg).__name__
            return [], _result(
                ua.StatusCodes.BadTypeMismatch,
                f"{command}: {name} must be {vtype.name} (got {got})",
                len(args),
                i,
            )
        problem = check(arg.Value)
        if problem is not None:
            return [], _result(
                ua.StatusCodes.BadOutOfRange, f"{command}: {name}: {problem}", len(args), i
            )
        values.append(arg.Value)
    return values, None


def run_command(cell: RemoteCell, command: Command, values: list[Any], caller: Caller) -> str:
    if command is Command.START:
        resume, retries = values
        options = StartOptions(resume or None, None if retries < 0 else retries)
        return cell.start(options, caller)
    if command is Command.SELECT_RECIPE:
        return cell.select_recipe(values[0], caller)
    return {
        Command.PAUSE: cell.pause,
        Command.RESUME: cell.resume,
        Command.STOP: cell.stop,
        Command.EMERGENCY_STOP: cell.emergency_stop,
        Command.RESET_FAULT: cell.reset_fault,
    }[command](caller)


def method_handler(cell: RemoteCell, command: Command, roles: dict[str, RemoteRole]):
    async def handler(_parent: ua.NodeId, *args: Any) -> ua.CallMethodResult:
        values, bad = check_arguments(command, args)
        if bad is not None:
            log.warning("OPC UA %s refused: %s", command, bad.OutputArguments[0].Value)
            return bad
        caller = caller_of(current_user.get(), roles)
        try:
            # in a worker thread: the window's cell answers from the GUI thread
            text = await asyncio.to_thread(run_command, cell, command, values, caller)
        except Refused as exc:
            status = (
                ua.StatusCodes.BadUserAccessDenied if exc.access else ua.StatusCodes.BadInvalidState
            )
            log.warning("OPC UA %s by %s refused: %s", command, caller, exc)
            return _result(status, str(exc), len(args))
        log.info("OPC UA %s by %s: %s", command, caller, text)
        return _result(ua.StatusCodes.Good, text, len(args))

    return handler


async def add_methods(
    cell_node: Any, ns: int, cell: RemoteCell, roles: dict[str, RemoteRole]
) -> None:
    for command in Command:
        inputs = []
        for name, vtype, description, _check in ARGUMENTS.get(command, ()):
            arg = ua.Argument()
            arg.Name, arg.DataType, arg.ValueRank = name, ua.NodeId(vtype.value), -1
            arg.Description = ua.LocalizedText(description)
            inputs.append(arg)
        out = ua.Argument()
        out.Name, out.DataType, out.ValueRank = "Text", ua.NodeId(V.String.value), -1
        out.Description = ua.LocalizedText("what the cell did, or why not")
        node = await cell_node.add_method(
            ua.NodeId(f"Cell/{command}", ns),
            ua.QualifiedName(str(command), ns),
            method_handler(cell, command, roles),
            inputs,
            [out],
        )
        await node.write_attribute(
            ua.AttributeIds.Description,
            ua.DataValue(ua.Variant(ua.LocalizedText(DESCRIPTIONS[command]))),
        )
