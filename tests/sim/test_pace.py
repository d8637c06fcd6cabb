"""Operators that pace careful segments by what they see and feel, and retry what can be
undone: more perception noise is slower, a peg on the rim is lifted and tried again,
an irreversible event still ends the episode at once, and nothing names a method."""

import ast
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

import teleguide.sim.operator
import teleguide.sim.pace
from teleguide.errors import ConfigError
from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.backend import make_sim_session
from teleguide.sim.hand import HandImpedance, Hands
from teleguide.sim.operator import SKILLS, ArmOperator
from teleguide.sim.pace import CarefulPace
from teleguide.sim.rollout import EpisodeRun, run_episode
from teleguide.sim.script import Retry, Waypoint
from teleguide.teleop.registry import METHODS

BASE = np.array([0.0, 0.35, 0.75])  # the left arm's mount in the world
OBJECT = BASE + np.array([0.45, 0.05, 0.05])


def _pace(**overrides) -> CarefulPace:
    args = dict(reference=0.003, bounds=(0.5, 1.2), time_constant=0.3, contact_feel=0.1)
    args.update(overrides)
    return CarefulPace(**args, contact_slowdown=0.6)


def _settle(pace: CarefulPace, noise: float, seed: int = 0, felt: float = 0.0) -> float:
    rng = np.random.default_rng(seed)
    for k in range(200):  # 4 s of looks at 50 Hz
        pace.see(0.02 * k, rng.normal(0, noise, 3))
        factor = pace.step(0.02, felt)
    return factor


def test_pace_falls_with_what_it_sees_and_stays_in_bounds():
    clean, noisy, awful = (_settle(_pace(), n) for n in (0.001, 0.003, 0.05))
    assert clean > noisy > awful
    assert clean == pytest.approx(1.2, abs=0.01)  # the bound, not more
    assert awful == pytest.approx(0.5, abs=0.01)
    # An image that lags by a steady offset is as bad as one that shakes.
    lagging = _pace()
    for k in range(200):
        lagging.see(0.02 * k, np.full(3, 0.004))
        factor = lagging.step(0.02, 0.0)
    assert factor < clean


def test_felt_contact_slows_the_rest_of_the_segment():
    pace = _pace()
    free = _settle(pace, 0.001)
    touched = _settle(pace, 0.001, felt=0.2)
    assert touched == pytest.approx(0.6 * free, rel=0.02)
    pace.begin_segment()  # a new segment: contact is noticed afresh
    assert _settle(pace, 0.001) == pytest.approx(free, rel=0.02)
    with pytest.raises(ConfigError, match="0 < min <= max"):
        _pace(bounds=(1.2, 0.5))


def _careful_script(retry: Retry | None = None) -> list[Waypoint]:
    above = lambda seen: seen["thing"] + np.array([0, 0, 0.12])  # noqa: E731
    at = lambda seen: seen["thing"] + np.array([0, 0, 0.03])  # noqa: E731
    return [
        Waypoint(above, 0.0),
        Waypoint(at, 1.0, speed_scale=0.4, retry=retry),
        Waypoint(above, 1.0, dwell=0.5),
    ]


def _drive(params, script, seconds, seed=3):
    """One hand on the left leader under ``gello``, seeing its own tool as well."""
    platform, session = make_sim_session("gello")
    kin, eye = ArmKinematics(), ArmKinematics()
    _, rot = kin.fk(XARM7_HOME)
    rng = np.random.default_rng(seed)
    op = ArmOperator(params, script, platform.couplings["left"], kin, BASE, rot, rng)
    hand = Hands([op], HandImpedance.on_leaders(platform, [params], ["left"]))
    segments: dict[int, float] = {}

    def hook(t, leader, follower):
        tool = eye.fk(follower["left_joint.pos"])[0] + BASE
        op.observe(t, {"thing": OBJECT, "left_tcp": tool})
        q_l, dq_l = leader["left_joint.pos"], leader["left_joint.vel"]
        tau = hand.torque(t, q_l[None], dq_l[None])[0]
        session.teleop.set_hand_torque("left", tau, trigger_torque=0.2 * op.grip)
        segments.setdefault(op.index, t)

    session.servo_hooks.append(hook)
    session.run(seconds)
    return op, segments


def test_more_perception_noise_runs_the_careful_segment_slower():
    expert = SKILLS["expert"]
    times = []
    for noise in (expert.noise_std, 4 * expert.noise_std):
        op, segments = _drive(replace(expert, noise_std=noise), _careful_script(), 9.0)
        assert op.done
        times.append(segments[2] - segments[1])  # the careful segment, dwell included
    assert times[1] > 1.1 * times[0]


def test_a_visible_miss_is_retried_then_given_up():
    always = Retry(
        missed=lambda seen: True,
        back_off=Waypoint(lambda seen: seen["left_tcp"] + np.array([0, 0, 0.03]), 1.0),
        resume=1,
        cause="never_there",
    )
    params = replace(SKILLS["expert"], max_attempts=3)
    op, segments = _drive(params, _careful_script(always), 14.0)
    assert op.retries == 2 and op.gave_up_cause == "never_there"
    assert op.gave_up_at is not None and 2 not in segments  # never moved on
    never = replace(always, missed=lambda seen: False)
    op, segments = _drive(params, _careful_script(never), 9.0)
    assert op.retries == 0 and op.gave_up_at is None and 2 in segments


def _misjudged(bias) -> Callable[[EpisodeRun], None]:
    """Set the right hand's per-episode misjudgement (m, world axes) before the run."""

    def setup(run: EpisodeRun) -> None:
        run.hands.arms[1].bias = np.array(bias, dtype=float)

    return setup


def test_a_peg_stopped_on_the_rim_is_retried_and_can_then_succeed():
    # A misjudgement of 9 mm along the line of sight lands the peg on the rim, beyond the
    # 2 mm clearance and 4 mm chamfer: not a failure, but a miss the operator sees. The
    # fresh looks after it are drawn as usual.
    episode = run_episode("peg_insert", "factr", "expert", 10_000, setup=_misjudged([0.009, 0, 0]))
    assert episode.attempts >= 2
    assert episode.outcome.success, episode.outcome


def test_a_cup_set_down_beside_the_target_is_placed_again_and_succeeds():
    # 16 mm off: beside the 15 mm target, still in hand; the fresh look is drawn as usual.
    episode = run_episode(
        "cup_handover", "factr", "expert", 10_000, setup=_misjudged([0.016, 0, 0])
    )
    assert episode.attempts == 2
    assert episode.outcome.success, episode.outcome


def test_an_irreversible_event_ends_the_episode_at_once():
    knocked = np.zeros(4)
    mujoco.mju_axisAngle2Quat(knocked, np.array([1.0, 0, 0]), 1.2)

    def knock_at_2_s(run: EpisodeRun) -> None:
        model, data = run.platform.model, run.platform.data
        adr = model.jnt_qposadr[model.body("peg").jntadr[0]]

        def knock(t, leader, follower):
            if 2.0 <= t < 2.0 + 1.5 * run.platform.dt:  # knock the peg over, once
                data.qpos[adr + 3 : adr + 7] = knocked

        run.session.servo_hooks.append(knock)

    episode = run_episode("peg_insert", "factr", "expert", 10_000, setup=knock_at_2_s)
    assert episode.outcome.cause == "peg_knocked_over"
    assert 2.0 <= episode.outcome.event_time <= 2.1  # the next policy tick
    assert episode.attempts == 1


@pytest.mark.parametrize("module", [teleguide.sim.operator, teleguide.sim.pace])
def test_the_operator_imports_nothing_that_names_a_method(module):
    tree = ast.parse(Path(module.__file__).read_text())
    imported = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            imported += [node.module or ""] + [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            imported += [a.name for a in node.names]
    for name in imported:
        assert not name.startswith(("teleguide.teleop", "teleguide.assist")), name
        parts = set(name.lower().replace(".", "_").split("_"))
        assert not parts & set(METHODS), name
