"""The rendered torque points the leader along the actor's correction, in simulation."""

from __future__ import annotations

import numpy as np

from teleguide.assist.guidance import DIRECTIONS, Guidance, GuidanceConfig
from teleguide.data.schema import (
    ENVIRONMENT,
    STATE,
    action_slices,
    action_vector,
    observation_vector,
)
from teleguide.robot.arm import XARM7_HOME
from teleguide.sim.backend import make_sim_session
from teleguide.teleop.methods import Guided

ALIGNED = {  # a known aligned pose, a few degrees from home on three joints
    "left": np.asarray(XARM7_HOME) + np.array([0.12, 0.08, 0, -0.1, 0, 0, 0]),
    "right": np.asarray(XARM7_HOME) + np.array([-0.1, 0.06, 0, 0.08, 0, 0, 0]),
}
FOLLOWER_POS = {"left": slice(0, 7), "right": slice(30, 37)}  # in observation.state


class _Calibration:
    tau = 0.5

    def normalise(self, q):
        return np.asarray(q, dtype=float)


class TowardAligned:
    """An actor that corrects the follower toward the aligned pose; a critic that
    scores the current command as failing (so g = 1)."""

    calibration = _Calibration()
    obs_dim, act_dim = 60, 16
    observation_keys = (STATE, ENVIRONMENT)
    directions = DIRECTIONS  # the stub's action, whichever is asked

    def evaluate(self, s, a, failure=True, direction="actor"):
        pi = np.zeros((len(s), 16))
        for side, cols in action_slices().items():
            pi[:, cols] = 2.0 * (ALIGNED[side] - s[:, FOLLOWER_POS[side]])
        return np.zeros(len(s)), np.ones(len(s)) if failure else None, pi


def _distance_after(model, seconds=1.5) -> tuple[float, float]:
    platform, session = make_sim_session("factr")
    gains = {s: platform.couplings[s].gain for s in ("left", "right")}
    guidance = Guidance(
        model, GuidanceConfig(dt_s=platform.dt, law="attractor"), action_slices(), gains
    )
    method = Guided(session.method, guidance, platform.dt)
    session.method = method

    def policy(frame):
        obs = observation_vector(frame.leader, frame.follower, np.zeros(0), (STATE, ENVIRONMENT))
        method.policy_tick(frame.t, obs, action_vector(frame.command))

    session.policy_hooks.append(policy)

    def distance():
        q = platform.teleoperator().get_action()
        return sum(
            float(
                np.linalg.norm(platform.couplings[s].to_follower(q[f"{s}_joint.pos"]) - ALIGNED[s])
            )
            for s in ("left", "right")
        )

    before = distance()
    session.run(seconds)
    return before, distance()


def test_leader_moves_toward_the_aligned_pose_under_guidance_only():
    before, guided = _distance_after(TowardAligned())
    _, unguided = _distance_after(None)
    print(
        f"distance to the aligned pose: start {before:.3f}, guided {guided:.3f}, "
        f"unguided {unguided:.3f} rad"
    )
    assert guided < 0.5 * before
    assert abs(unguided - before) < 0.05 * before
