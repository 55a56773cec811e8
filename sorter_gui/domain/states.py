"""The states a sorting job, its pick attempts and its records go through, as ``StrEnum``s: each
member is equal to (and written as) its lower-case string, so the records and the JSON summaries
read the same as the bare strings they replaced."""

from __future__ import annotations

import enum


class JobState(enum.StrEnum):
    """The running job's state machine."""

    IDLE = "idle"
    CAPTURING = "capturing"
    DETECTING = "detecting"
    PLANNING = "planning"
    PICKING = "picking"
    VERIFYING = "verifying"
    PAUSED = "paused"
    DONE = "done"
    STOPPED = "stopped"
    FAULTED = "faulted"
    INTERRUPTED = "interrupted"
    # the job did what it could; parts are left that need a person (each listed with why)
    NEEDS_OPERATOR = "needs operator"

    @property
    def finished(self) -> bool:
        return self in FINISHED_JOB_STATES


FINISHED_JOB_STATES = frozenset(
    (
        JobState.DONE,
        JobState.STOPPED,
        JobState.FAULTED,
        JobState.INTERRUPTED,
        JobState.NEEDS_OPERATOR,
    )
)

# the states whose time the job's summary adds up
PHASES = (
    JobState.CAPTURING,
    JobState.DETECTING,
    JobState.PLANNING,
    JobState.PICKING,
    JobState.VERIFYING,
)


class RecordedState(enum.StrEnum):
    """A job's state in the records (coarser than :class:`JobState`: no phases)."""

    RUNNING = "running"
    PAUSED = "paused"
    DONE = "done"
    STOPPED = "stopped"
    FAULTED = "faulted"
    INTERRUPTED = "interrupted"
    NEEDS_OPERATOR = "needs operator"


RESUMABLE_STATES = (RecordedState.INTERRUPTED, RecordedState.STOPPED, RecordedState.FAULTED)
LIVE_STATES = (RecordedState.RUNNING, RecordedState.PAUSED)  # a job some process still runs


class PickStatus(enum.StrEnum):
    """One pick attempt: ``picking`` while it runs, ``picked`` when the arm is done, then
    ``done`` (the part is gone), ``missed`` (verification still sees it) or ``failed`` (the arm
    refused); ``interrupted`` when the motion was cut short (a resume settles it: ``done`` or
    ``aborted``)."""

    PICKING = "picking"
    PICKED = "picked"
    DONE = "done"
    MISSED = "missed"
    FAILED = "failed"
    INTERRUPTED = "interrupted"
    ABORTED = "aborted"

    @property
    def pending(self) -> bool:
        """The outcome is not known for sure yet."""
        return self in PENDING_STATUSES

    @property
    def unsuccessful(self) -> bool:
        """The part was not sorted by this attempt (the arm refused, or it is still there)."""
        return self in (PickStatus.FAILED, PickStatus.MISSED)


PENDING_STATUSES = (PickStatus.PICKING, PickStatus.PICKED, PickStatus.INTERRUPTED)
FINAL_STATUSES = (PickStatus.DONE, PickStatus.MISSED, PickStatus.FAILED, PickStatus.ABORTED)


class RoundKind(enum.StrEnum):
    """What a round's frame was taken for."""

    DETECT = "detect"
    VERIFY = "verify"


class JobEventKind(enum.StrEnum):
    """The kinds of the notes a job writes to its records."""

    REJECTED = "rejected"
    SETTLED = "settled"
    OBSTACLE = "obstacle"  # a stranger seen on the table (never picked)
    SINGULATED = "singulated"  # a push that separates a cluster
    NEEDS_OPERATOR = "needs operator"  # what is left, and why
    DRIFT = "drift"  # the camera moved since calibration, and what the job did about it
