"""The client's side of the firmware's command queue.

``CommandQueue`` sends queued commands, keeps what was sent and has not finished (index and
expected duration), and blocks until the firmware's *current index* (the last finished command)
reaches a target, reading the alarms in the same loop, with a timeout derived from the expected
durations. At most ``max_outstanding`` commands are in flight.

A lost queued ack is never answered by resending blindly (the arm would move twice): the queue
stops sending, waits until every acknowledged command has run, then watches the index for the
command's own expected time plus ``settle_s``. If the index moves on to last + 1 the command was
enqueued (and has run, once); if it does not, it never arrived and is sent again. After every
clear (stop, e-stop, alarm, timeout) the index is learnt afresh with a harmless queued
``WAIT 0``: cleared commands never finish, so the indices they were given mean nothing.

The queued horizon is short: with ``motion_horizon=1`` (the default) a motion is sent only when
everything sent before it has finished, so the firmware never holds more than the motion that
is running plus the gripper changes and dwells that follow it. However this process ends (kill
-9, power loss of the computer) no further motion can start after the current one.

Two faults are told apart from a plain timeout while waiting: a link that stays silent (no valid
reply for ``link_lost_s``) raises :class:`ArmLinkError`, and a queue that stops making progress
was stopped or cleared from elsewhere (another program, the arm's own controls) and raises
:class:`ArmStopped`: a motion that has not moved for ``stall_s``, or a dwell or gripper change
still unfinished ``stall_s`` after the time it can take, with the index stuck.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from sorter_gui.domain.arm import ArmAlarm, ArmError, ArmLinkError, ArmStopped
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.link import NoReply, SerialLink

log = logging.getLogger(__name__)

RESEND_ATTEMPTS = 3


@dataclass
class Pending:
    index: int
    duration_s: float  # expected, in the arm's own time
    what: str
    motion: bool = False
    steady: bool = False  # a motion that keeps moving until it ends (not homing's search)


class CommandQueue:
    """Queued commands of one :class:`SerialLink`. ``gen`` arguments are the link's e-stop
    generation an operation started in: once an e-stop bumps it, everything raises
    :class:`ArmStopped` and nothing more is sent."""

    def __init__(
        self,
        link: SerialLink,
        *,
        time_scale: float = 1.0,
        max_outstanding: int = 16,
        poll_interval_s: float = 0.01,
        settle_s: float = 0.5,
        sync_attempts: int = 3,
        motion_horizon: int | None = 1,
        link_lost_s: float = 3.0,
        stall_s: float = 1.0,
        on_clear: Callable[[], None] = lambda: None,
    ) -> None:
        if motion_horizon is not None and motion_horizon != 1:
            raise ValueError(f"motion_horizon must be 1 or None, got {motion_horizon}")
        self.link = link
        self.time_scale = time_scale
        self.max_outstanding = max_outstanding
        self.poll_interval_s = poll_interval_s
        self.settle_s = settle_s
        self.sync_attempts = sync_attempts
        self.motion_horizon = motion_horizon
        self.link_lost_s = link_lost_s
        self.stall_s = stall_s
        self._on_clear = on_clear
        self._lock = threading.RLock()
        self._pending: deque[Pending] = deque()
        self._last_index: int | None = None  # last acknowledged queued index
        self.current = 0  # last current index read
        self._need_start = False
        self._resync = True
        self._stopped = False  # stop() paused it; cleared when execution restarts
        self._wakeup = threading.Event()

    @property
    def outstanding(self) -> int:
        with self._lock:
            return len(self._pending)

    @property
    def last_index(self) -> int | None:
        with self._lock:
            return self._last_index

    # --- sending ---------------------------------------------------------------------

    def sync(self, gen: int) -> int:
        """Learn the firmware's latest queued index with a queued WAIT 0, resent until
        acknowledged (running it twice does nothing)."""
        with self._lock:
            self._pending.clear()  # whatever was cleared never finishes
        for _ in range(self.sync_attempts):
            try:
                index = p.unpack_u64(self.link.request(p.wait_ms(0), generation=gen).params)
            except NoReply:
                continue
            with self._lock:
                self._pending.append(Pending(index, 0.0, "WAIT 0 (sync)"))
                self._last_index = index
                self._resync = False
            return index
        raise ArmLinkError(f"the arm on {self.link.port} does not acknowledge queued commands")

    def enqueue(
        self,
        frame: p.Frame,
        duration_s: float,
        what: str,
        gen: int,
        *,
        motion: bool = False,
        steady: bool | None = None,
    ) -> int:
        """Send one queued command (waiting while ``max_outstanding`` are in flight, and for a
        motion under the short horizon until the queue is idle); return its queued index."""
        if motion and self.motion_horizon == 1:
            self.wait_idle(gen)
        while self.outstanding >= self.max_outstanding:
            with self._lock:
                oldest = self._pending[0].index
            self.wait_for(oldest, gen)
        if self._need_start:
            self.link.request(p.queue_control(p.Cmd.QUEUE_START), generation=gen)
            with self._lock:
                self._need_start = False
                self._stopped = False
        if self._resync:
            self.sync(gen)
        for _attempt in range(RESEND_ATTEMPTS):
            last = self.last_index
            try:
                reply = self.link.request(
                    frame,
                    generation=gen,
                    # a late ack of an earlier command must not pass for this one's
                    accept=_newer_than(last),
                )
                index = p.unpack_u64(reply.params)
            except NoReply:
                found = self._recover_lost_ack(what, duration_s, gen)
                if found is None:
                    continue  # proven never enqueued: sending it again is safe
                index = found
            with self._lock:
                self._last_index = index
                steady_motion = motion if steady is None else steady
                self._pending.append(Pending(index, duration_s, what, motion, steady_motion))
            return index
        raise ArmError(f"the arm did not take {what}: its acknowledgement was lost 3 times")

    def _recover_lost_ack(self, what: str, duration_s: float, gen: int) -> int | None:
        """Decide whether a command whose ack was lost is in the queue (its index) or not
        (None): wait for everything before it, then watch the index."""
        last = self.last_index
        log.warning("ack of queued %s lost; checking whether it was enqueued", what)
        if last is None:
            raise ArmError(f"ack of queued {what} lost before any queued index was known")
        if self._stopped:
            raise ArmError(f"ack of queued {what} lost while the queue is paused by stop()")
        self.wait_for(last, gen)
        deadline = time.monotonic() + duration_s * 1.5 * self.time_scale + self.settle_s
        current: int | None = None
        while True:
            try:
                current = self.poll(gen)
            except NoReply:
                current = None
            if current is not None and current >= last + 1:
                log.info("queued %s was enqueued as %d and has run", what, last + 1)
                return last + 1
            if time.monotonic() >= deadline:
                break
            self._sleep(gen)
        if current is None:
            raise ArmLinkError(f"ack of queued {what} lost and the arm stopped answering")
        log.warning(
            "queued %s was never enqueued (index stayed %d); sending it again", what, current
        )
        return None

    # --- waiting ---------------------------------------------------------------------

    def poll(self, gen: int) -> int:
        """Read the current index and the alarms once; raise on alarms or an e-stop."""
        if gen != self.link.generation:
            raise ArmStopped("motion aborted by an emergency stop")
        reply = self.link.request(p.get(p.Cmd.QUEUE_CURRENT_INDEX), generation=gen)
        current = p.unpack_u64(reply.params)
        alarms = p.unpack_alarms(self.link.request(p.get(p.Cmd.ALARMS), generation=gen).params)
        if alarms:
            self.abort()
            raise ArmAlarm(f"arm alarm: {p.describe_alarms(alarms)}", alarms)
        with self._lock:
            self.current = current
            while self._pending and self._pending[0].index <= current:
                self._pending.popleft()
        return current

    def wait_for(self, index: int, gen: int) -> None:
        """Block until the current index >= ``index``; time out after 1.5 x the expected
        time + 2 s (then force-stop and clear: nothing stale may run later). A silent link
        raises :class:`ArmLinkError`, a queue stopped from elsewhere :class:`ArmStopped`."""
        with self._lock:
            expected = sum(i.duration_s for i in self._pending if i.index <= index)
        expected *= self.time_scale
        limit = expected * 1.5 + 2.0
        deadline = time.monotonic() + limit
        seen: int | None = None
        since = last_reply = still_at = time.monotonic()
        still: tuple[float, ...] | None = None  # the pose at still_at (reset when the index moves)
        while True:
            try:
                current = self.poll(gen)
            except NoReply:
                current = None  # the firmware goes quiet for a while when homing
            now = time.monotonic()
            if current is not None:
                last_reply = now
                if current >= index:
                    return
            elif now - last_reply > self.link_lost_s:
                raise ArmLinkError(
                    f"the arm on {self.link.port} stopped answering (no valid reply for "
                    f"{now - last_reply:.1f} s while waiting for queued command {index}); it may "
                    "still be running what it was sent"
                )
            if current is not None:
                if current != seen:
                    seen, since, still = current, now, None
                head_s, head_moves = self._head()
                allowed = head_s * self.time_scale * 1.5
                # a motion must keep moving; a dwell or gripper change may stand still a while
                window = self.stall_s if head_moves else allowed + self.stall_s
                if self._stopped:
                    # stop(): the running command finishes, nothing after it does
                    if now - since > allowed + self.settle_s:
                        raise ArmStopped(f"stopped before queued command {index} ran")
                elif still is None:
                    still, still_at = self._pose(gen), now
                elif now - still_at > window and (pose := self._pose(gen)):
                    if max(abs(a - b) for a, b in zip(pose, still, strict=True)) > 0.01:
                        still, still_at = pose, now  # still moving
                    else:
                        self.abort()
                        raise ArmStopped(
                            f"the arm's queue was stopped or cleared from elsewhere (another "
                            f"program, or the arm's own controls): queued command {index} never "
                            f"ran (index stuck at {current}, the arm not moving)"
                        )
            if now >= deadline:
                self.abort()
                raise ArmError(
                    f"timed out after {limit:.1f} s waiting for queued command {index} "
                    f"(current index {current}, expected about {expected:.1f} s); queue cleared"
                )
            self._sleep(gen)

    def wait_idle(self, gen: int) -> None:
        with self._lock:
            last = self._pending[-1].index if self._pending else None
        if last is not None:
            self.wait_for(last, gen)

    def _sleep(self, gen: int) -> None:
        self._wakeup.wait(self.poll_interval_s)  # an e-stop wakes it at once
        if gen != self.link.generation:
            raise ArmStopped("motion aborted by an emergency stop")

    def _pose(self, gen: int) -> tuple[float, ...] | None:
        try:
            reply = p.unpack_pose(self.link.request(p.get(p.Cmd.POSE), generation=gen).params)
        except NoReply:
            return None
        return (reply.x, reply.y, reply.z, reply.r)

    def _head(self) -> tuple[float, bool]:
        """(expected seconds, is a motion) of the first unfinished command."""
        with self._lock:
            if not self._pending:
                return 0.0, False
            head = self._pending[0]
            return head.duration_s, head.steady

    # --- stopping --------------------------------------------------------------------

    def abort(self) -> None:
        """Force-stop and clear after an alarm or a timeout (best effort, logged)."""
        try:
            self.link.priority_request(p.queue_control(p.Cmd.QUEUE_FORCE_STOP))
            self.link.priority_request(p.queue_control(p.Cmd.QUEUE_CLEAR))
        except ArmError as exc:
            log.error("could not stop and clear the queue: %s", exc)
        self.cleared()

    def cleared(self, *, stopped: bool = False) -> None:
        """The firmware queue was cleared: restart execution and resync before the next send."""
        with self._lock:
            if not stopped:
                self._pending.clear()
            self._need_start = True
            self._resync = True
            self._stopped = stopped
        self._on_clear()

    def wake(self) -> None:
        """Wake every waiter now (they then see the new e-stop generation)."""
        self._wakeup.set()
        self._wakeup.clear()


def _newer_than(last: int | None) -> Callable[[p.Frame], bool]:
    def accept(frame: p.Frame) -> bool:
        return _queued_index(frame) > (-1 if last is None else last)

    return accept


def _queued_index(frame: p.Frame) -> int:
    try:
        return p.unpack_u64(frame.params)
    except p.ProtocolError:
        return -1
