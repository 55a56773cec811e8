"""``sorter-arm``: drive a DOBOT Magician from the shell, or serve the emulator.

    sorter-arm [--port PORT] pose | home | move X Y Z [R] [--mode jump|movj|movl]
               | grip open|close|off | alarms | clear-alarms | estop
    sorter-arm emulate [--time-scale S] [--drop P] [--corrupt P] [--delay S]

Every command waits for completion; ``pose`` and ``alarms`` print JSON. Exit status: 0 done,
1 arm or port error (no arm, no reply, the arm held by another program), 2 bad usage, 3 target
refused (nothing sent), 4 alarm, 128 + N killed by signal N (SIGTERM, SIGHUP, SIGINT: the arm is
force-stopped and its queue cleared first). ``estop`` is the one command that reaches an arm
another program holds.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from collections.abc import Sequence

from sorter_gui import cli_common, paths
from sorter_gui.cli_common import finite, integer, number, positive, probability
from sorter_gui.domain.arm import (
    ArmAlarm,
    ArmError,
    ArmInUse,
    ArmLimitError,
    GripperState,
    MoveMode,
    Pose,
)
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.client import DobotMagician
from sorter_gui.hardware.dobot.connection import FORCE_STOP_AND_CLEAR
from sorter_gui.hardware.dobot.emulator import DobotEmulator, Faults
from sorter_gui.hardware.dobot.link import estop_from_outside
from sorter_gui.hardware.exit_guard import ExitGuard, ExitSignal, run_guarded
from sorter_gui.log import setup_logging

log = logging.getLogger(__name__)

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
PROGRAM = "sorter-arm"
EXIT_ERROR, EXIT_USAGE, EXIT_REFUSED, EXIT_ALARM = 1, 2, 3, 4
READ_ONLY = {"pose", "alarms", "clear-alarms", "estop"}
PROG = "sorter-arm"
GRIP_STATES = {"open": GripperState.OPEN, "close": GripperState.CLOSED, "off": GripperState.OFF}


def build_parser() -> argparse.ArgumentParser:
    parser = cli_common.make_parser(
        PROG,
        "Drive a DOBOT Magician over its serial protocol. Commands that move the arm write a "
        f"rotating log file (default {paths.log_file(PROG)}).",
    )
    parser.add_argument("--port", help="serial port (default: find the arm by USB VID/PID)")
    parser.add_argument(
        "--timeout",
        type=number(above=0.0, high=60.0),
        default=0.3,
        help="reply timeout per request, s (default 0.3)",
    )
    sub = cli_common.add_subcommands(parser)
    sub.add_parser("pose", help="print the current pose as JSON")
    sub.add_parser("home", help="run the homing sequence")
    move = sub.add_parser("move", help="move to X Y Z [R] (mm, deg) and wait")
    for axis in ("x", "y", "z"):
        move.add_argument(axis, type=finite, help=f"{axis} in mm")
    move.add_argument("r", type=finite, nargs="?", default=None, help="tool angle in deg")
    move.add_argument(
        "--mode",
        choices=[m.value for m in MoveMode],
        default="jump",
        help="jump: lift, travel, lower (default); movj: joint move; movl: straight line",
    )
    grip = sub.add_parser("grip", help="open or close the gripper, or switch the pump off")
    grip.add_argument("state", choices=sorted(GRIP_STATES), help="open, close or off")
    sub.add_parser("alarms", help="print the active alarms as JSON")
    sub.add_parser("clear-alarms", help="clear all alarms")
    sub.add_parser("estop", help="force-stop the arm and clear its queue")
    emulate = sub.add_parser("emulate", help="serve the DOBOT emulator on a pty until Ctrl+C")
    emulate.add_argument("--time-scale", type=positive, default=1.0, help="motion time factor")
    emulate.add_argument("--drop", type=probability, default=0.0, help="reply drop probability")
    emulate.add_argument("--serial", default="EMU-0001", help="the arm's serial number")
    emulate.add_argument(
        "--corrupt", type=probability, default=0.0, help="reply corruption probability"
    )
    emulate.add_argument(
        "--delay", type=number(0.0, 60.0), default=0.0, help="seconds added to replies"
    )
    emulate.add_argument(
        "--seed", type=integer(0, 2**32 - 1), default=0, help="seed of the injected faults"
    )
    emulate.add_argument(
        "--baud",
        type=integer(1, 10_000_000),
        default=None,
        help="add the wire time of this baud rate to replies",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        # the arm's commands keep a log file in the user's log folder; the emulator does not
        log_file = cli_common.log_file(args, PROG, by_default=args.command != "emulate")
    except cli_common.UsageError as exc:
        return cli_common.fail(PROG, exc)
    setup_logging(cli_common.log_level(args, logging.WARNING), log_file)
    if log_file is not None and args.command not in READ_ONLY:
        print(f"{PROG}: log file {log_file}", file=sys.stderr)
    try:
        if args.command == "emulate":
            return _emulate(args)
        return _run(args)
    except ArmLimitError as exc:
        return _fail(str(exc), EXIT_REFUSED)
    except ArmAlarm as exc:
        return _fail(str(exc), EXIT_ALARM)
    except (ArmError, ValueError) as exc:
        return _fail(str(exc), EXIT_ERROR)
    except ExitSignal as exc:
        return _fail(f"{exc.why}: arm force-stopped and its queue cleared", exc.exit_code)
    except KeyboardInterrupt:
        return _fail("interrupted", EXIT_ERROR)


def _fail(message: str, code: int) -> int:
    print(f"sorter-arm: error: {message}", file=sys.stderr)
    return code


def _run(args: argparse.Namespace) -> int:
    target: Pose | None = None
    if args.command == "move":
        target = Pose(args.x, args.y, args.z, 0.0 if args.r is None else args.r)
        if args.r is None:
            target = DobotMagician().limits.fit_rotation(target)
        DobotMagician().limits.check(target)  # refuse before even opening the port
    arm = DobotMagician(
        args.port,
        request_timeout_s=args.timeout,
        clear_on_connect=args.command not in READ_ONLY,
        pump_off_on_close=args.command != "grip",
        program=PROGRAM,
    )
    if args.command == "estop":
        return _estop(arm, args.port)
    # the command runs in a worker thread; the main thread waits, so a signal stops the arm
    # from a thread that holds none of the driver's locks
    with ExitGuard(arm.emergency_stop) as guard:
        return run_guarded(lambda: _command(arm, args, target), guard)


def _estop(arm: DobotMagician, port: str | None) -> int:
    try:
        with arm:
            arm.emergency_stop()
    except ArmInUse as exc:  # held by another program: the e-stop still goes to the arm
        estop_from_outside(exc.port, FORCE_STOP_AND_CLEAR * 2)
        print(f"sorter-arm: e-stop sent to the arm on {exc.port}, held by {_holder(exc)}")
    return 0


def _holder(exc: ArmInUse) -> str:
    return exc.program if exc.pid is None else f"{exc.program} (pid {exc.pid})"


def _command(arm: DobotMagician, args: argparse.Namespace, target: Pose | None) -> int:
    with arm:
        if args.command == "pose":
            pose, joints = arm.pose(), arm.joints()
            print(
                json.dumps(
                    {"x": pose.x, "y": pose.y, "z": pose.z, "r": pose.r, "joints": list(joints)}
                )
            )
        elif args.command == "home":
            arm.home()
        elif args.command == "move":
            assert target is not None
            arm.move_to(target, MoveMode(args.mode))
        elif args.command == "grip":
            arm.set_gripper(GRIP_STATES[args.state])
        elif args.command == "alarms":
            codes = arm.alarms()
            print(
                json.dumps(
                    {
                        "alarms": [
                            {"code": c, "hex": f"0x{c:02X}", "name": p.alarm_name(c)} for c in codes
                        ]
                    }
                )
            )
        elif args.command == "clear-alarms":
            arm.clear_alarms()
    return 0


def _emulate(args: argparse.Namespace) -> int:
    faults = Faults(drop_reply=args.drop, corrupt_reply=args.corrupt, delay_s=args.delay)
    emulator = DobotEmulator(
        time_scale=args.time_scale,
        faults=faults,
        seed=args.seed,
        baudrate=args.baud,
        serial_number=args.serial,
    )
    done = threading.Event()
    # installed explicitly: a shell starting us in the background may have ignored SIGINT
    handlers = {sig: signal.signal(sig, lambda *_: done.set()) for sig in STOP_SIGNALS}
    with emulator:
        print(emulator.port, flush=True)
        print(f"DOBOT emulator serving on {emulator.port}; Ctrl+C to stop", file=sys.stderr)
        done.wait()
    for sig, handler in handlers.items():
        signal.signal(sig, handler)
    return 0


if __name__ == "__main__":
    sys.exit(main())
