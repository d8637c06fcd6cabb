"""How a part held in the gripper gives way to a push: along the fingers' closing axis,
and across it.

Each finger of the simulated gripper is its own force-limited position servo
(``robot/gripper.py``, ``kp`` 2000 N/m). Closed on a part, each pushes with ``kp`` times
how far short of its target it stands. A push on the part along the closing axis moves
both fingers with it, against the two servos' springs, and faster once a finger is at its
force limit. A real Robotiq 2F-85 drives both fingers through one linkage that the part cannot
back-drive. Across the axis only the pads' friction can give, and it holds until it slips.
This is the mechanism ``docs/tasks.md`` gives for ``soybean_scoop``'s knocked dishes,
whose lug is pinched along the scoop's push.

The gripper hangs from a fixed flange, pointing down, in the followers' world's contact
settings (elliptic cones, ``impratio``, the noslip pass), closed on a 2 cm, 40 g box. A
horizontal force on the box ramps from 0 to ``--force`` over 2 s, once along the closing
axis and once across it, and the box's displacement from where it was held is printed.

    python examples/gripper_push.py --force 60
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from teleguide.robot.gripper import GripperParams, add_gripper
from teleguide.sim.scene import SceneConfig

RAMP_S = 2.0
PART_HALF = 0.01  # m: the box is 2 cm across the pads
PART_MASS = 0.04  # kg


def _world() -> tuple[mujoco.MjModel, mujoco.MjData, int, tuple[str, str]]:
    spec = mujoco.MjSpec()
    scene = SceneConfig()  # the followers' world's contact settings
    spec.option.timestep = scene.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = scene.impratio
    spec.option.noslip_iterations = scene.noslip_iterations
    # Pointing down: the gripper's z to -z, its closing axis (y) to world -y.
    flange = spec.worldbody.add_body(name="flange", pos=[0, 0, 0.5], quat=[0, 1, 0, 0])
    params = GripperParams()
    handles = add_gripper(spec, flange, "", params, contype=1, conaffinity=1)
    tcp_z = 0.5 - params.tcp_offset
    part = spec.worldbody.add_body(name="part", pos=[0, 0, tcp_z])
    part.add_freejoint()
    part.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[PART_HALF] * 3,
        mass=PART_MASS,
        friction=[0.6, 0.005, 0.0001],
        condim=4,
        contype=1,
        conaffinity=1,
    )
    model = spec.compile()
    return model, mujoco.MjData(model), model.body("part").id, handles.actuators


def displacement(direction: np.ndarray, force: float) -> np.ndarray:
    """The part's displacement (m) at 25%, 50% and 100% of the ramp to ``force`` (N)
    along ``direction``, after the fingers have closed on it."""
    model, data, part, actuators = _world()
    for name in actuators:  # close: each finger's target past the part's face
        data.ctrl[model.actuator(name).id] = model.actuator(name).ctrlrange[1]
    for _ in range(int(1.0 / model.opt.timestep)):  # close and settle, no push
        mujoco.mj_step(model, data)
    held = data.xpos[part].copy()
    out = []
    steps = int(RAMP_S / model.opt.timestep)
    marks = {steps // 4, steps // 2, steps}
    for k in range(1, steps + 1):
        data.xfrc_applied[part, :3] = direction * force * k / steps
        mujoco.mj_step(model, data)
        if k in marks:
            out.append(float(np.dot(data.xpos[part] - held, direction)))
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--force", type=float, default=60.0, help="N at the end of the ramp")
    args = parser.parse_args()
    fractions = (0.25, 0.5, 1.0)
    print("| push | " + " | ".join(f"{args.force * f:.0f} N" for f in fractions) + " |")
    print("|---|" + "---|" * len(fractions))
    for name, direction in (("along the closing axis", (0, 1, 0)), ("across it", (1, 0, 0))):
        moved = displacement(np.array(direction, float), args.force)
        print(f"| {name} | " + " | ".join(f"{m * 1000:.1f} mm" for m in moved) + " |")


if __name__ == "__main__":
    main()
