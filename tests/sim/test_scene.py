"""Both worlds step under random bounded commands without warnings (Menagerie-style)."""

import mujoco
import numpy as np
import pytest

from conftest import assert_finite_state, warnings_raised
from teleguide.arms import SIDES
from teleguide.sim.scene import build_follower_scene, build_leader_scene


def _step_random(model, data, seconds, seed, hold=0.1):
    """Random controls inside each actuator's range, held for ``hold`` seconds."""
    rng = np.random.default_rng(seed)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    steps_per_hold = max(1, round(hold / model.opt.timestep))
    for i in range(round(seconds / model.opt.timestep)):
        if i % steps_per_hold == 0:
            data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)


@pytest.mark.parametrize("seed", [0, 1])
def test_follower_world_steps_2s_under_random_commands(seed):
    model = build_follower_scene().spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    _step_random(model, data, 2.0, seed)
    assert warnings_raised(data) == {}
    assert_finite_state(data)


def test_leader_world_steps_2s_under_random_torques():
    model = build_leader_scene().spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    _step_random(model, data, 2.0, seed=2)
    assert warnings_raised(data) == {}
    assert_finite_state(data)


def test_follower_holds_itself_against_gravity():
    model = build_follower_scene().spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    q0 = data.qpos.copy()
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert np.abs(data.qpos - q0).max() < 2e-3
    # Gravity is real: the servos carry it, inside their torque limits.
    assert np.abs(data.qfrc_gravcomp).max() > 5.0


def test_follower_falls_without_servo_power():
    """No hidden support: with the servos off the arm collapses under gravity."""
    model = build_follower_scene().spec.compile()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    q0 = data.qpos.copy()
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert np.abs(data.qpos - q0).max() > 0.1


def test_scene_has_cameras_and_separate_leader_world():
    scene = build_follower_scene()
    model = scene.spec.compile()
    for cam in ("front", "left", "right", "left_wrist", "right_wrist"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam) >= 0
    leaders = build_leader_scene().spec.compile()
    assert leaders.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    names = {model.body(i).name for i in range(model.nbody)}
    assert not any(n.endswith("handle") for n in names)


def test_arms_collide_with_each_other_but_not_with_themselves():
    model = build_follower_scene().spec.compile()

    def collide(g1, g2):
        a, b = model.geom(g1), model.geom(g2)
        return bool(a.contype & b.conaffinity) or bool(b.contype & a.conaffinity)

    for side in SIDES:
        other = "right" if side == "left" else "left"
        assert not collide(f"{side}_pad_a", f"{side}_pad_b")
        assert collide(f"{side}_pad_a", f"{other}_pad_b")
        assert collide(f"{side}_pad_a", "table")
