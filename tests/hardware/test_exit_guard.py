"""``ExitGuard`` in real processes driving the emulated DOBOT: an uncaught exception in a helper
thread or in the main thread stops the arm before the traceback and the process ends."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from dobot_fixtures import arm_settled
from support import wait_until

from sorter_gui.hardware.dobot import DobotEmulator
from sorter_gui.hardware.dobot import protocol as p

SCRIPT = textwrap.dedent(
    """
    import sys, threading, time
    from sorter_gui.domain.arm import MoveMode, Pose
    from sorter_gui.hardware.dobot import DobotMagician
    from sorter_gui.hardware.exit_guard import ExitGuard, ExitSignal, run_guarded

    arm = DobotMagician(sys.argv[1], program="guard-test")
    arm.connect()
    arm.set_speed(5.0)  # 100 mm: 20 s
    guard = ExitGuard(arm.emergency_stop).install()

    if sys.argv[2] == "thread":
        def helper() -> None:
            while arm.pose().x < 201.0:
                time.sleep(0.01)
            raise RuntimeError("a bug in a helper thread")
        threading.Thread(target=helper, name="helper").start()
        try:
            run_guarded(lambda: arm.move_to(Pose(300.0, 0.0, 50.0, 0.0), MoveMode.MOVL), guard)
        except ExitSignal as exc:
            print(f"exit: {exc.why}", file=sys.stderr)
            sys.exit(exc.exit_code)
    else:
        arm.queue_move(Pose(300.0, 0.0, 50.0, 0.0), MoveMode.MOVL)
        while arm.pose().x < 201.0:
            time.sleep(0.01)
        raise RuntimeError("a bug in the main thread")
    """
)


@pytest.mark.parametrize("where", ["thread", "main"])
def test_an_uncaught_exception_stops_the_arm_first(where: str) -> None:
    with DobotEmulator(time_scale=1.0) as emu:
        proc = subprocess.run(
            [sys.executable, "-c", SCRIPT, emu.port, where],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 1, proc.stderr
        err = proc.stderr
        assert {"thread": "a bug in a helper thread", "main": "a bug in the main thread"}[
            where
        ] in err
        if where == "thread":
            assert "exit: uncaught RuntimeError in thread helper" in err  # status 1, no hang
        stop_logged = err.index("stopping the arm")
        assert stop_logged < err.index("Traceback")  # the arm first, then the traceback
        assert (p.Cmd.QUEUE_FORCE_STOP, 1) in [f.key for f in emu.received]
        # the process has exited: once the arm has settled, nothing can start on it any more
        wait_until(lambda: arm_settled(emu), 10.0, "the arm to stop")
        moves = [e for e in emu.executed if e.cmd is p.Cmd.PTP_CMD]
        assert moves[-1].status == "aborted" and emu.pose.x < 299.0
