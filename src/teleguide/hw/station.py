"""A teleoperation session on the real station: the simulation's session loop, on
wall-clock time, with the start and stop a lab needs.

:func:`run_station` connects the leaders and the followers, refuses to start while they
are not aligned (naming the joints), ramps the leaders' torque (gravity compensation
and force feedback) and the followers' commands in over ``ramp`` seconds, runs the
leader law at the servo rate with a :class:`~teleguide.hw.rate.RateKeeper`, and on
leaving, however it leaves (the end, Ctrl-C, a fault, any exception), zeroes the
leaders' current, turns their torque off and stops the followers, in that order.

The leader law's gravity model is the simulated leader's (``SimPlatform``): a leader
built to other dimensions needs its own model there.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.assist.guidance import Guidance, GuidanceConfig
from teleguide.assist.model import AssistModel
from teleguide.data.schema import action_slices
from teleguide.errors import ConfigError, HardwareError
from teleguide.hw.assist import STATION_GUIDANCE, PolicyTick, check_station_model
from teleguide.hw.dynamixel.calibration import load as load_calibration
from teleguide.hw.dynamixel.config_dynamixel import DynamixelLeaderConfig
from teleguide.hw.rate import RateKeeper, RateReport
from teleguide.hw.safety import DEFAULT_ALIGNMENT, Ramp, Shutdown, check_alignment
from teleguide.hw.xarm.config_xarm import XArmConfig
from teleguide.robot.coupling import JointCoupling
from teleguide.teleop.gravity import GravityCompensation
from teleguide.teleop.interfaces import Robot, Teleoperator
from teleguide.teleop.methods import ForceFeedbackConfig, Guided, TeleopMethod, make_leader_law
from teleguide.teleop.session import PolicyHook, Session, SessionConfig


@dataclass(frozen=True)
class StationConfig:
    """The station: leaders, followers, the leader law and the start-up settings."""

    leader: DynamixelLeaderConfig
    follower: XArmConfig
    method: str = "factr"  # a leader law: passive, gello or factr
    ramp: float = 2.0  # s over which torque and commands come in at start
    alignment: float = DEFAULT_ALIGNMENT  # rad: the largest start gap allowed
    session: SessionConfig = field(default_factory=SessionConfig)


def load_station(path: Path) -> StationConfig:
    """A station from a JSON file: ``leader`` (``calibration`` files per side,
    ``current_limit`` per joint in A, and optionally ``baudrate``, ``watchdog``,
    ``max_missed_reads``), ``follower`` (:class:`XArmConfig`'s fields), and optionally
    ``ramp`` and ``alignment`` (the leader law is the command's ``--method``); refusals
    name the file."""
    try:
        raw = json.loads(Path(path).read_text())
        leader = dict(raw["leader"])
        files = leader.pop("calibration")
        limit = tuple(leader.pop("current_limit"))
        arms = {}
        for side in SIDES:
            calibration = load_calibration(Path(files[side]))
            if calibration.side != side:
                raise HardwareError(
                    f"{files[side]}: calibrates the {calibration.side} leader, named for {side}"
                )
            arms[side] = calibration.arm_config(limit, source=files[side])
        extra = {k: raw[k] for k in ("ramp", "alignment") if k in raw}
        return StationConfig(
            leader=DynamixelLeaderConfig(arms=arms, **leader),
            follower=XArmConfig(**raw["follower"]),
            **extra,
        )
    except HardwareError:
        raise
    except (OSError, ValueError, KeyError, TypeError, ConfigError) as error:
        raise HardwareError(f"{path}: not a usable station file ({error!r})") from None


def _stop_followers(robot: Robot, stop: dict[str, np.ndarray]) -> None:
    if robot.is_connected:
        robot.send_action(stop)


class _RampedIn(TeleopMethod):
    """A leader law whose torque, and the followers' commands, rise from zero over the
    ramp (a full-gain start kicks: gravity compensation against a leader that is not
    yet held, a follower that jumps its tracking error)."""

    def __init__(self, law: TeleopMethod, ramp: Ramp, servo_dt: float) -> None:
        self.law, self.ramp, self.servo_dt = law, ramp, servo_dt
        self.name = law.name
        self.ticks = 0

    def leader_torque(self, leader, follower, out) -> None:
        self.law.leader_torque(leader, follower, out)
        gain = self.ramp(self.ticks * self.servo_dt)
        self.ticks += 1
        if gain < 1.0:
            for side in SIDES:
                out[f"{side}_joint.effort"] *= gain

    def adjust_command(self, command: dict[str, np.ndarray]) -> None:
        self.law.adjust_command(command)
        gain = self.ramp((self.ticks - 1) * self.servo_dt)
        if gain < 1.0:
            for side in SIDES:
                command[f"{side}_joint.vel"] *= gain


def run_station(
    config: StationConfig,
    robot: Robot,
    teleop: Teleoperator,
    couplings: Mapping[str, JointCoupling],
    gravity: GravityCompensation,
    duration: float,
    policy_hooks: Sequence[PolicyHook] = (),
    model: AssistModel | None = None,
    guidance: GuidanceConfig = STATION_GUIDANCE,
) -> RateReport:
    """Teleoperate for ``duration`` seconds (see the module), or until a policy hook
    returns True; the rate keeper's report. The hooks see every frame, the objects the
    session completes (a frame's command at the next frame): kept, they are the
    recording (:mod:`teleguide.hw.recording`). With ``model`` (checked by
    :func:`teleguide.hw.assist.check_station_model` before anything connects), the leader
    law gets the value-guided impedance on top (``ours`` on ``factr``), ramped in with it."""
    if model is not None:
        check_station_model(model, "given to run_station")
    dt = config.session.servo_dt
    keeper = RateKeeper(dt)
    # Leaving, however it happens: the followers' last command replaced by a stop (their
    # threads would keep renewing it), the leaders' current and torque off, then the
    # followers stopped and disconnected.
    stop = {f"{s}_joint.vel": np.zeros(N_JOINTS) for s in SIDES}
    steps: list[tuple[str, Callable[[], object]]] = [
        ("followers told to stop", partial(_stop_followers, robot, stop)),
        ("leaders off", teleop.disconnect),
        ("followers stopped", robot.disconnect),
    ]
    with Shutdown(steps):
        teleop.connect()
        robot.connect()
        leader, follower = teleop.get_action(), robot.get_observation()
        on_follower = {s: couplings[s].to_follower(leader[f"{s}_joint.pos"]) for s in SIDES}
        check_alignment(
            on_follower, {s: follower[f"{s}_joint.pos"] for s in SIDES}, config.alignment
        )
        law = make_leader_law(
            config.method, gravity, dict(couplings), ForceFeedbackConfig(servo_dt=dt)
        )
        hooks = list(policy_hooks)
        if model is not None:
            timing = replace(guidance, dt_pi=config.session.policy_dt, dt_s=dt)
            gains = {s: couplings[s].gain for s in SIDES}
            guided = Guided(law, Guidance(model, timing, action_slices(), gains), dt)
            hooks.insert(0, PolicyTick(guided, tuple(model.observation_keys)))
            law = guided
        session = Session(
            robot=robot,
            teleop=teleop,
            method=_RampedIn(law, Ramp(config.ramp), dt),
            couplings=couplings,
            advance=keeper,
            config=config.session,
            policy_hooks=hooks,
        )
        session.run(duration)
    return keeper.report()
