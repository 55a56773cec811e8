"""The bottom floor every layer reads: value types and conventions, no dependency of ours.

- :mod:`~sorter_gui.domain.angles`: the direction convention, undirected angles, the gripper's
  angle for a part.
- :mod:`~sorter_gui.domain.arm`: poses, workspace limits, move modes, gripper state, the arm
  errors.
- :mod:`~sorter_gui.domain.catalogue`: part names, colours, the parts catalogue.
- :mod:`~sorter_gui.domain.part_rules`: the classical detector's rule for a part.
- :mod:`~sorter_gui.domain.states`: pick, job and round states.
"""
