"""The two-arm layout every stage shares, with no dependencies: which sides there are,
in what order, and how many joints each arm has."""

from __future__ import annotations

SIDES = ("left", "right")  # bimanual keys are prefixed f"{side}_", in this order
N_JOINTS = 7  # joints per arm (xArm 7 follower, matched leader)
