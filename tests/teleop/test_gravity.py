"""Leader gravity compensation holds a leader still; without it the leader falls."""

import numpy as np
import pytest

from teleguide.errors import ConfigError
from teleguide.robot.arm import XARM7_HOME
from teleguide.sim.backend import make_sim_session

# A pose that loads the shoulder and elbow, so that gravity torque beats joint friction.
REACH = np.array([0.0, 0.6, 0.0, 0.5, 0.0, 0.6, 0.0])


def _drift(method: str, gain: float = 1.0, seconds: float = 2.0) -> float:
    platform, session = make_sim_session(method, gravity_gain=gain)
    platform.reset({"left": REACH, "right": XARM7_HOME})
    q0 = platform.teleoperator().get_action()["left_joint.pos"].copy()
    session.run(seconds)
    q1 = platform.teleoperator().get_action()["left_joint.pos"]
    return float(np.abs(q1 - q0).max())


def test_gravity_compensation_holds_the_leader_still():
    assert _drift("gello") < 1e-3


def test_without_gravity_compensation_the_leader_falls():
    assert _drift("passive") > 0.1


def test_partial_compensation_lets_it_sag():
    assert _drift("gello", gain=0.5) > 1e-2


def test_gain_must_be_valid():
    with pytest.raises(ConfigError):
        make_sim_session("gello", gravity_gain=float("nan"))


def test_rows_give_the_same_torques_as_the_sides_and_zero_on_a_non_finite_side():
    gravity = make_sim_session("gello")[1].method.gravity
    q = np.stack([REACH, XARM7_HOME])
    by_side = {s: t.copy() for s, t in gravity.update({"left": q[0], "right": q[1]}).items()}
    rows = gravity.update_rows(q)
    assert np.array_equal(rows, np.stack([by_side["left"], by_side["right"]]))
    assert np.abs(rows).max() > 0.1
    q[1, 2] = np.nan
    rows = gravity.update_rows(q)
    assert np.array_equal(rows[0], by_side["left"]) and np.all(rows[1] == 0.0)
    with pytest.raises(ValueError, match="one row per side"):
        gravity.update_rows(REACH)
