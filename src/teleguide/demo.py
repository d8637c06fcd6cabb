"""The press demo: force feedback on the simulated platform, side by side.

A hand on the left leader presses the follower's gripper onto a block, past its top (a
depth misjudgement), through a finite stiffness, once per leader method, so the effect
of force feedback on contact torque and on the leader shows side by side. ``teleguide
demo`` prints it before running the whole pipeline (:mod:`teleguide.eval.pipeline`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.backend import PlatformConfig, SimLeaderPair, SimPlatform, make_sim_session
from teleguide.sim.scene import LEFT_BIT, RIGHT_BIT, WORLD_BIT, SceneConfig, build_follower_scene
from teleguide.sim.script import min_jerk

BLOCK_HEIGHT = 0.12  # m above the table


def add_block(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    """A rigid block under the left gripper's home pose."""
    spec.worldbody.add_geom(
        name="block",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[0.40, config.base_y, config.table_height + BLOCK_HEIGHT / 2],
        size=[0.05, 0.05, BLOCK_HEIGHT / 2],
        rgba=[0.3, 0.5, 0.8, 1],
        contype=WORLD_BIT,
        conaffinity=WORLD_BIT | LEFT_BIT | RIGHT_BIT,
    )


@dataclass
class PressResult:
    """What one press showed."""

    method: str
    peak_tau_ext: float  # Nm, largest contact torque on any left follower joint
    peak_feedback: float  # Nm, largest torque rendered on the left leader
    pushed_back: float  # rad, how far the leader stayed from where the hand aimed
    tracking_error: float  # rad, mean |S q_l - q_f| before contact
    rtf: float


def press(method: str, overshoot: float = 0.04, stiffness: float = 4.0) -> PressResult:
    """Drive the left leader from home to ``overshoot`` below the block top, hold, lift."""
    scene = build_follower_scene(add_objects=add_block)
    platform = SimPlatform(PlatformConfig(), follower_scene=scene)
    platform, session = make_sim_session(method, platform=platform)
    kin = ArmKinematics()
    pos, rot = kin.fk(XARM7_HOME)
    above, pressed = pos.copy(), pos.copy()
    above[2] = BLOCK_HEIGHT + 0.03
    pressed[2] = BLOCK_HEIGHT - overshoot
    S = platform.couplings["left"]
    waypoints = [S.to_leader(XARM7_HOME)]
    for target in (above, pressed, pressed, above):
        waypoints.append(S.to_leader(kin.ik(target, rot, q_init=XARM7_HOME).q))
    durations = (1.5, 1.5, 1.0, 1.0)
    starts = np.cumsum((0.0, *durations))
    teleop = session.teleop
    if not isinstance(teleop, SimLeaderPair):  # the hand below pushes on simulated leaders
        raise TypeError(f"press needs a simulated leader pair, got {type(teleop).__name__}")
    log: dict[str, list[float]] = {"tau_ext": [], "feedback": [], "push": [], "err": []}

    def hand(t, leader, follower):
        k = min(int(np.searchsorted(starts, t, side="right")) - 1, len(durations) - 1)
        s = min_jerk((t - starts[k]) / durations[k])
        ref = waypoints[k] + s * (waypoints[k + 1] - waypoints[k])
        q_l, dq_l = leader["left_joint.pos"], leader["left_joint.vel"]
        teleop.set_hand_torque("left", stiffness * (ref - q_l) - 0.08 * dq_l)
        log["tau_ext"].append(np.abs(follower["left_joint.tau_ext"]).max())
        log["feedback"].append(np.abs(teleop.rendered["left"] - _gravity(session)).max())
        log["push"].append(np.abs(ref - q_l).max())
        log["err"].append(np.abs(S.to_follower(q_l) - follower["left_joint.pos"]).max())

    session.servo_hooks.append(hand)
    start = time.perf_counter()
    session.run(float(starts[-1]))
    rtf = float(starts[-1]) / (time.perf_counter() - start)
    contact_start = round(starts[1] / platform.dt)
    return PressResult(
        method=method,
        peak_tau_ext=float(np.max(log["tau_ext"])),
        peak_feedback=float(np.max(log["feedback"])),
        pushed_back=float(np.max(log["push"][contact_start:])),
        tracking_error=float(np.mean(log["err"][:contact_start])),
        rtf=rtf,
    )


def _gravity(session) -> np.ndarray:
    """The gravity part of the last rendered torque (the method computed it on that
    tick), so the feedback shows on its own; zero for a method without compensation."""
    gravity = getattr(session.method, "gravity", None)
    return np.zeros(7) if gravity is None else gravity.out["left"]


def press_table(methods: tuple[str, ...]) -> list[PressResult]:
    """Run the press for each method and print a table."""
    results = [press(m) for m in methods]
    print("\nGripper pressed 4 cm past a block top by a hand of 4 Nm/rad on the left leader")
    header = "| method | peak contact torque (Nm) | peak force feedback (Nm) "
    header += "| leader pushed back (rad) | tracking error (mrad) | real-time factor |"
    print(header)
    print("|" + "---|" * 6)
    for r in results:
        print(
            f"| {r.method} | {r.peak_tau_ext:.1f} | {r.peak_feedback:.2f} | {r.pushed_back:.3f} "
            f"| {1e3 * r.tracking_error:.1f} | {r.rtf:.1f}x |"
        )
    return results
