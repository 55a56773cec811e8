"""The jaws' room at a grasp: free, turned within the tolerance, or blocked and by what."""

from __future__ import annotations

import numpy as np

from sorter_gui.planning.grasp_clearance import (
    UNSEEN,
    Footprint,
    JawGeometry,
    choose_grasp,
    lies_on,
    rectangle,
)
from sorter_gui.planning.singulation import plan_push, swept

JAWS = JawGeometry(7.0, 2.5, 11.0)


def axial(offset: float) -> float:
    return abs(((offset + 90.0) % 180.0) - 90.0)


def test_a_part_alone_is_grasped_across_its_axis() -> None:
    choice = choose_grasp(10.0, 20.0, 30.0, 2.5, JAWS, [])
    assert choice.free and choice.offset_deg == 0.0 and choice.axis_deg == 30.0


def test_a_neighbour_side_by_side_blocks_every_grasp_and_is_named() -> None:
    neighbour = Footprint("n1", rectangle(0.0, 3.0, 0.0, 12.0, 2.5))  # 0.25 mm from its side
    choice = choose_grasp(0.0, 0.0, 0.0, 2.5, JAWS, [neighbour], tolerance_deg=10.0)
    assert not choice.free and choice.blocked_by == "n1" and not choice.by_stranger
    assert "n1" in choice.reason


def test_a_grasp_turns_within_the_tolerance_to_clear_a_corner() -> None:
    # a small thing just beyond one jaw's end: the straight grasp lands on it, a 5 degree one
    # clears it (the jaw's end swings away)
    corner = Footprint("n1", rectangle(4.0, 6.75, 0.0, 1.0, 1.0))
    choice = choose_grasp(0.0, 0.0, 0.0, 2.0, JAWS, [corner], tolerance_deg=10.0, step_deg=5.0)
    assert choice.free and axial(choice.offset_deg) == 5.0
    tight = choose_grasp(0.0, 0.0, 0.0, 2.0, JAWS, [corner], tolerance_deg=0.0, step_deg=5.0)
    assert not tight.free and tight.blocked_by == "n1"


def test_a_jaw_may_catch_the_outer_edge_of_a_thing_but_not_land_on_it() -> None:
    edge = Footprint("far", rectangle(0.0, 10.5, 0.0, 10.0, 5.0))  # centre beyond the jaw
    assert choose_grasp(0.0, 0.0, 0.0, 2.0, JAWS, [edge], tolerance_deg=0.0).free
    middle = Footprint("under", rectangle(0.0, 6.75, 0.0, 3.0, 1.0))  # under the jaw's middle
    assert choose_grasp(0.0, 0.0, 0.0, 2.0, JAWS, [middle], tolerance_deg=0.0).blocked_by == "under"


def test_a_stranger_in_the_way_and_unexplained_foreground_block_too() -> None:
    stranger = Footprint("s1", rectangle(0.0, 3.2, 0.0, 6.0, 3.0), stranger=True)
    choice = choose_grasp(0.0, 0.0, 0.0, 2.5, JAWS, [stranger])
    assert choice.blocked_by == "s1" and choice.by_stranger
    seen: list[np.ndarray] = []

    def half_full(poly: np.ndarray) -> float:
        seen.append(poly)
        return 0.5

    unseen = choose_grasp(0.0, 0.0, 0.0, 2.5, JAWS, [], occupied=half_full)
    assert unseen.blocked_by == UNSEEN and seen
    assert choose_grasp(0.0, 0.0, 0.0, 2.5, JAWS, [], occupied=lambda p: 0.05).free


def test_the_symmetric_grasp_is_taken_when_the_wrist_reaches_only_that() -> None:
    choice = choose_grasp(0.0, 0.0, 40.0, 2.5, JAWS, [], reachable=lambda a: a % 360 > 180)
    assert choice.free and choice.offset_deg == 180.0
    none = choose_grasp(0.0, 0.0, 40.0, 2.5, JAWS, [], reachable=lambda a: False)
    assert not none.free and none.blocked_by is None and "reach" in none.reason


def test_overlapping_parts_lie_on_each_other_touching_ones_do_not() -> None:
    a = Footprint("a", rectangle(0.0, 0.0, 0.0, 12.0, 3.0))
    across = Footprint("b", rectangle(4.0, 0.0, 90.0, 12.0, 3.0))
    touching = Footprint("c", rectangle(0.0, 3.1, 0.0, 12.0, 3.0))
    assert lies_on(a, across) and not lies_on(a, touching)


def test_a_push_slides_a_blocked_part_where_it_has_room_and_touches_nothing_else() -> None:
    target = Footprint("t", rectangle(0.0, 0.0, 0.0, 12.0, 2.5))
    neighbour = Footprint("n", rectangle(0.0, 2.8, 0.0, 12.0, 2.5))
    assert not choose_grasp(0.0, 0.0, 0.0, 2.5, JAWS, [neighbour]).free

    def frees(moved: Footprint) -> bool:
        x, y = moved.centre
        return choose_grasp(x, y, 0.0, 2.5, JAWS, [neighbour]).free

    push = plan_push(target, [neighbour], JAWS, frees=frees)
    assert push is not None and push.frees and push.part_id == "t"
    start, end = np.array(push.start), np.array(push.end)
    path = swept(JAWS, start, end, push.axis_deg)
    from sorter_gui.planning.grasp_clearance import overlap

    assert not overlap(path, neighbour.corners)  # the jaws never touch the neighbour
    assert overlap(path, target.corners)  # but do sweep the part
    walled = [
        neighbour,
        *(
            Footprint(f"w{i}", rectangle(x, y, a, 40.0, 3.0))
            for i, (x, y, a) in enumerate(((0.0, -4.0, 0.0), (12.0, 0.0, 90.0), (-12.0, 0.0, 90.0)))
        ),
    ]
    assert plan_push(target, walled, JAWS) is None  # boxed in: no push
