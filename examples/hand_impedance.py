"""How far a torque on the leader turns it while a simulated hand holds the handle.

For an expert and a novice holding still at the default start pose, a step of 0.8 Nm is
applied to one leader joint at a time (gravity-compensated leader, no tremor) and the
joint's steady-state deflection printed, with the old model's (30 Nm/rad on every
joint) beside it. A person's wrist gives: 0.8 Nm should turn a wrist joint by tenths of
a radian, and a shoulder joint by hundredths at most.

Two readings: "alone" holds the leader's other joints where they are, so the joint meets
only its own stiffness, the diagonal of ``K_q``; "free" leaves every joint free, so the
leader reconfigures under the hand: a shoulder torque then mostly swings the elbow
through the self-motion that a grasp does not constrain (at this pose the first joint
is 0.72 of that motion). The two closing lines are the "alone" reading.

    .venv/bin/python examples/hand_impedance.py
"""

from __future__ import annotations

import numpy as np

from teleguide.arms import N_JOINTS
from teleguide.diagnostics.hand import hold_still
from teleguide.sim.backend import SimPlatform
from teleguide.sim.operator import SKILLS, OperatorParams

WRISTS, SHOULDERS = (4, 5, 6), (0, 1)  # joint indices


def deflection(params: OperatorParams, joint: int, alone: bool, platform: SimPlatform) -> float:
    """Steady-state turn (rad) of ``joint`` under 0.8 Nm on it alone."""
    applied = np.zeros(N_JOINTS)
    applied[joint] = 0.8
    locked = [k for k in range(N_JOINTS) if k != joint] if alone else []
    return float(hold_still(params, applied, locked=locked, platform=platform)[joint])


def main() -> None:
    platform = SimPlatform()
    table = {
        (skill, alone): [deflection(SKILLS[skill], j, alone, platform) for j in range(N_JOINTS)]
        for skill in ("expert", "novice")
        for alone in (True, False)
    }
    print("steady-state deflection (rad) of each leader joint under 0.8 Nm, hand holding still")
    print("| joint | expert alone | expert free | novice alone | novice free | old model |")
    print("|---|---|---|---|---|---|")
    for j in range(N_JOINTS):
        cells = " | ".join(
            f"{table[skill, alone][j]:.3f}"
            for skill in ("expert", "novice")
            for alone in (True, False)
        )
        old = np.zeros(N_JOINTS)
        old[j] = 0.8
        print(f"| {j + 1} | {cells} | {hold_still(None, old, platform=platform)[j]:.3f} |")
    expert = np.abs(table["expert", True])
    print(f"wrist deflection rad: {max(expert[j] for j in WRISTS):.3f}")
    print(f"shoulder deflection rad: {max(expert[j] for j in SHOULDERS):.3f}")


if __name__ == "__main__":
    main()
