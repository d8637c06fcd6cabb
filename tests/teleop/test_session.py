"""The dual-rate loop: tracking lag, recorded frames, force feedback, methods."""

import numpy as np
import pytest

from teleguide.errors import ConfigError
from teleguide.robot.arm import XARM7_HOME
from teleguide.sim.backend import make_sim_session
from teleguide.teleop.session import SessionConfig

# Stated lag of follower behind leader under the default servo and tracking gains.
MAX_TRACKING_LAG_S = 0.030


def _hand_hook(platform, session, amplitude, freq, joint):
    """A hand holding the left leader through a finite stiffness, moving one joint."""
    teleop = session.teleop
    q0 = platform.couplings["left"].to_leader(XARM7_HOME)
    log = {"t": [], "leader": [], "follower": []}

    def hook(t, leader, follower):
        ref = q0.copy()
        ref[joint] += amplitude * np.sin(2 * np.pi * freq * t)
        tau = 3.0 * (ref - leader["left_joint.pos"]) - 0.05 * leader["left_joint.vel"]
        teleop.set_hand_torque("left", tau)
        log["t"].append(t)
        log["leader"].append(platform.couplings["left"].to_follower(leader["left_joint.pos"]))
        log["follower"].append(follower["left_joint.pos"].copy())

    return hook, log


@pytest.mark.parametrize("joint", [0, 1, 3, 5])
def test_follower_tracks_a_torque_driven_leader_within_the_stated_lag(joint):
    platform, session = make_sim_session("factr")
    hook, log = _hand_hook(platform, session, amplitude=0.3, freq=0.5, joint=joint)
    session.servo_hooks.append(hook)
    session.run(4.0)
    lead = np.array(log["leader"])[500:, joint]
    follow = np.array(log["follower"])[500:, joint]
    assert np.ptp(lead) > 0.3  # the hand really moved the leader
    # Least-squares lag: follow(t) ~ lead(t - lag) ~ lead(t) - lag * dlead/dt.
    rate = np.gradient(lead, platform.dt)
    lag = float(np.dot(lead - follow, rate) / np.dot(rate, rate))
    assert 0.0 <= lag < MAX_TRACKING_LAG_S
    assert np.abs(lead - follow).max() < 0.03


def test_frames_are_recorded_at_the_policy_rate():
    _, session = make_sim_session("gello", session_config=SessionConfig(policy_dt=0.04))
    frames = session.run(1.0)
    assert len(frames) == 25
    np.testing.assert_allclose(np.diff([f.t for f in frames]), 0.04)
    assert set(frames[0].command) == {
        f"{s}_{k}" for s in ("left", "right") for k in ("joint.vel", "gripper.pos")
    }


def test_policy_hook_can_stop_the_session():
    _, session = make_sim_session("gello")
    session.policy_hooks.append(lambda frame: frame.t >= 0.2)
    frames = session.run(5.0)
    assert frames[-1].t == pytest.approx(0.2)


def test_factr_reflects_external_torque_and_gello_does_not():
    platform, factr = make_sim_session("factr")
    _, gello = make_sim_session("gello", platform=platform)
    leader = platform.teleoperator().get_action()
    follower = {k: v.copy() for k, v in platform.robot().get_observation().items()}
    follower["left_joint.tau_ext"][:] = [0, 40.0, 0, -20.0, 0, 0, 0]
    out_f = {k: np.zeros(7) for k in ("left_joint.effort", "right_joint.effort")}
    out_g = {k: np.zeros(7) for k in out_f}
    for _ in range(500):  # long enough for the torque filter to settle
        factr.method.leader_torque(leader, follower, out_f)
    gello.method.leader_torque(leader, follower, out_g)
    diff = out_f["left_joint.effort"] - out_g["left_joint.effort"]
    k, db = factr.method.config.k_ff, factr.method.config.deadband
    np.testing.assert_allclose(diff, -k * np.array([0, 40.0 - db, 0, -(20.0 - db), 0, 0, 0]))
    np.testing.assert_allclose(out_f["right_joint.effort"], out_g["right_joint.effort"])


def test_force_feedback_filter_attenuates_a_one_tick_impulse():
    platform, factr = make_sim_session("factr")
    leader = platform.teleoperator().get_action()
    follower = {k: v.copy() for k, v in platform.robot().get_observation().items()}
    follower["left_joint.tau_ext"][1] = 100.0
    out = {k: np.zeros(7) for k in ("left_joint.effort", "right_joint.effort")}
    factr.method.leader_torque(leader, follower, out)
    first = factr.method.filtered["left"][1]
    assert 0.0 < first < 0.2 * 100.0


def test_unknown_method_is_a_clear_error():
    with pytest.raises(KeyError, match="unknown leader law 'telepathy'; expected one of passive"):
        make_sim_session("telepathy")


def test_policy_period_must_be_a_multiple_of_the_servo_period():
    with pytest.raises(ConfigError, match="multiple"):
        SessionConfig(servo_dt=0.002, policy_dt=0.005)


def test_frame_action_is_the_mean_command_over_its_period():
    platform, session = make_sim_session("gello", session_config=SessionConfig(policy_dt=0.04))
    issued = []
    original = session.robot.send_action

    def spy(action):
        issued.append(action["left_joint.vel"].copy())
        return original(action)

    session.robot.send_action = spy
    hand = platform.teleoperator()
    session.servo_hooks.append(
        lambda t, leader, follower: hand.set_hand_torque("left", np.full(7, 0.3 * np.sin(9 * t)))
    )
    frames = session.run(0.2)
    per_period = session.config.servo_per_policy
    for k, frame in enumerate(frames):
        window = np.array(issued[k * per_period : (k + 1) * per_period])
        np.testing.assert_allclose(frame.command["left_joint.vel"], window.mean(0), atol=1e-12)
    assert np.abs(frames[2].command["left_joint.vel"]).max() > 1e-3  # it did move


def test_each_frame_keeps_the_peak_and_rms_of_the_servo_ticks_since_the_last():
    """The precursors of frame k are those of the ticks after frame k-1's, up to and
    with frame k's own: contact torques and follower-less-leader tracking errors."""
    platform, session = make_sim_session("factr", session_config=SessionConfig(policy_dt=0.04))
    hand = platform.teleoperator()
    readings = []

    def hook(t, leader, follower):
        hand.set_hand_torque("left", np.full(7, 0.4 * np.sin(11 * t)))
        error = {
            s: follower[f"{s}_joint.pos"]
            - platform.couplings[s].to_follower(leader[f"{s}_joint.pos"])
            for s in ("left", "right")
        }
        readings.append(
            {**{f"{s}_joint.tau_ext": follower[f"{s}_joint.tau_ext"].copy() for s in error},
             **{f"{s}_joint.tracking_error": e for s, e in error.items()}}
        )  # fmt: skip

    session.servo_hooks.append(hook)
    frames = session.run(0.3)
    per = session.config.servo_per_policy
    assert set(frames[0].precursors) == {
        f"{s}_joint.{q}_{stat}"
        for s in ("left", "right")
        for q in ("tau_ext", "tracking_error")
        for stat in ("peak", "rms")
    }
    for k, frame in enumerate(frames):
        ticks = readings[max(0, (k - 1) * per + 1) : k * per + 1]
        assert len(ticks) == (1 if k == 0 else per)
        for key in ticks[0]:
            window = np.array([r[key] for r in ticks])
            np.testing.assert_allclose(frame.precursors[f"{key}_peak"], np.abs(window).max(0))
            rms = np.sqrt((window**2).mean(0))
            np.testing.assert_allclose(frame.precursors[f"{key}_rms"], rms, rtol=1e-12)
    assert max(f.precursors["left_joint.tracking_error_peak"].max() for f in frames) > 1e-4
