"""One seeded episode: a task, a simulated operator, a method, and the monitor.

Everything random in an episode (initial state, the operator drawn from the
population, perception noise, tremor, VR jitter) comes from one seed, so the same seed
gives the same trajectory; and for a given seed the operator and the initial state are
the same under every method.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from teleguide.assist.guidance import Guidance, GuidanceConfig
from teleguide.data.schema import (
    ASSIST_FEATURES,
    action_names,
    action_slices,
    action_vector,
    observation_vector,
    state_names,
)
from teleguide.learn.export import NumpyModel
from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.backend import PlatformConfig, SimPlatform, make_sim_session
from teleguide.sim.monitor import Monitor, Outcome, SafetyLimits
from teleguide.sim.operator import ArmOperator, Hands, OperatorParams, sample_operator
from teleguide.sim.scene import SIDES, SceneConfig, build_follower_scene
from teleguide.sim.tasks import get_task
from teleguide.sim.tasks.base import DOWN_Y, Task
from teleguide.teleop.intent import IntentTeleoperator, VRConfig
from teleguide.teleop.methods import (
    Blend,
    ExplorationConfig,
    Exploring,
    Guided,
    TeleopMethod,
)
from teleguide.teleop.session import Session, SessionConfig

LEADER_METHODS = ("gello", "factr")
INTENT_METHODS = ("human", "vr")
BASELINE_METHODS = ("human", "gello", "vr", "factr")
# Assisted methods: the base leader method under them, and the fixed intensity if any.
# ours_no_cql and ours_no_aux are ours with a model trained with alpha = 0 or
# lambda_fail = 0: which model is the caller's choice.
ASSIST_METHODS = {
    "ours": ("factr", None),
    "ours_no_cql": ("factr", None),
    "ours_no_aux": ("factr", None),
    "ours_const_g": ("factr", 0.5),
    "ours_no_ff": ("gello", None),
    "blend": ("factr", None),
}
METHODS = BASELINE_METHODS + tuple(ASSIST_METHODS)
OBSERVE_PERIOD = 0.02  # s, the operator's eyes (a 50 Hz camera feed)
TRIGGER_SQUEEZE = 0.2  # Nm on the trigger for a full squeeze


@dataclass
class Episode:
    """A finished episode: identity, outcome, and its frames at the policy rate."""

    task: str
    method: str
    skill: str
    seed: int
    operator: OperatorParams
    outcome: Outcome
    frames: dict[str, np.ndarray] = field(repr=False)  # key -> (T, ...) arrays
    # Integral of |tau_hand|^2 over the episode (Nm^2 s), a workload proxy; NaN for the
    # methods without a leader (nothing is held).
    operator_effort: float = float("nan")
    exploration: ExplorationConfig = ExplorationConfig()  # torque on the leaders, if any

    def summary(self) -> dict:
        """JSON-ready identity and outcome."""
        return {
            "task": self.task,
            "method": self.method,
            "skill": self.skill,
            "seed": self.seed,
            "outcome": "success" if self.outcome.success else "failure",
            "cause": self.outcome.cause,
            "duration_s": self.outcome.time,
            "event_time_s": self.outcome.event_time,
            # Policy frame of the first irreversible event (the label y^(H) is built on it).
            "event_frame": (
                None
                if self.outcome.event_time is None
                else min(
                    int(np.searchsorted(self.frames["timestamp"], self.outcome.event_time)),
                    len(self.frames["timestamp"]) - 1,
                )
            ),
            "detail": self.outcome.detail,
            "operator": asdict(self.operator),
            **self.exploration.record(),
        }


_PLATFORMS: dict[str, SimPlatform] = {}  # compiled worlds, reused across episodes


def _platform(task: Task, scene: SceneConfig) -> SimPlatform:
    """One compiled platform per task, scene and process, reset for every episode."""
    key = f"{task.name}:{hash(scene)}"
    if key not in _PLATFORMS:
        follower = build_follower_scene(scene, add_objects=task.add_objects)
        _PLATFORMS[key] = SimPlatform(PlatformConfig(scene=scene), follower_scene=follower)
    return _PLATFORMS[key]


def episode_rngs(seed: int) -> dict[str, np.random.Generator]:
    """Independent streams for each random part of an episode, from one seed."""
    # Appending a name keeps the earlier streams: a child depends only on its index.
    names = ("init", "operator", "left", "right", "device", "explore")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {n: np.random.default_rng(c) for n, c in zip(names, children, strict=True)}


def run_episode(
    task_name: str,
    method: str,
    skill: str,
    seed: int,
    scene: SceneConfig = SceneConfig(),
    limits: SafetyLimits = SafetyLimits(),
    vr: VRConfig = VRConfig(),
    model: Path | str | NumpyModel | None = None,
    guidance: GuidanceConfig = GuidanceConfig(),
    exploration: ExplorationConfig = ExplorationConfig(),
) -> Episode:
    """Run one episode to success, failure or time-out; assisted methods use ``model``, a
    checkpoint directory or a loaded model (no model: they render no guidance). A
    ``exploration`` with ``std > 0`` adds exploration torque on the leaders (for data
    collection; the methods under evaluation run without it)."""
    if method not in METHODS:
        raise KeyError(f"unknown method {method!r}; expected one of {METHODS}")
    if exploration.std > 0 and method in INTENT_METHODS:
        raise ValueError(f"{method!r} has no leader arm to perturb")
    task = get_task(task_name, scene)
    platform = _platform(task, scene)
    rngs = episode_rngs(seed)
    platform.reset()
    task.randomize(platform.model, platform.data, rngs["init"])
    mujoco.mj_forward(platform.model, platform.data)
    platform.contact.update(platform.data)
    params = sample_operator(skill, int(rngs["operator"].integers(2**31)))

    loaded = _load_model(model, task) if method in ASSIST_METHODS else None
    session = _session(platform, method, vr, rngs["device"], loaded, guidance)
    guided = session.method if isinstance(session.method, Guided) else None
    if exploration.std > 0:
        config = replace(exploration, servo_dt=platform.dt)
        session.method = Exploring(session.method, config, rngs["explore"])
    assist_log: dict[str, list] = {k: [] for k in ASSIST_FEATURES}
    kin = ArmKinematics(scene.follower)
    progress: dict[str, int] = {}
    script = task.script()
    bases = {s: platform.model.body(f"{s}_mount").pos.copy() for s in SIDES}
    operators = {
        s: ArmOperator(
            params, script[s], platform.couplings[s], kin, bases[s], DOWN_Y, rngs[s], progress, s
        )
        for s in SIDES
    }
    hands = Hands([operators[s] for s in SIDES])
    monitor = Monitor(task, platform.model, scene, limits)
    observe_every = max(1, round(OBSERVE_PERIOD / platform.dt))
    tick = {"n": 0}
    effort = {"sum": 0.0}  # sum over servo ticks of |tau_hand|^2, both hands
    teleop = session.teleop
    is_intent = isinstance(teleop, IntentTeleoperator)
    features: list[np.ndarray] = []
    squeeze = np.zeros(len(SIDES))
    tcp_sites = [(s, platform.model.site(f"{s}_tcp").id) for s in SIDES]
    follower_arrays = session.robot.joint_arrays

    def operator_hook(t, leader, follower):
        if tick["n"] % observe_every == 0:
            seen = task.objects(platform.model, platform.data)
            for s, site in tcp_sites:
                operators[s].observe(t, {**seen, f"{s}_tcp": platform.data.site_xpos[site].copy()})
        tick["n"] += 1
        if is_intent:  # nothing to feel: no leader under the hand
            if not hands.started:
                hands.start(np.stack([leader[f"{s}_joint.pos"] for s in SIDES]))
            for s, q, arm in zip(SIDES, hands.intention(t), hands.arms, strict=True):
                teleop.set_intent(s, q, arm.grip)
        else:
            tau = hands.torque(t, *teleop.joint_arrays())
            for i, arm in enumerate(hands.arms):
                squeeze[i] = TRIGGER_SQUEEZE * arm.grip
            teleop.set_hand_torques(tau, squeeze)
            effort["sum"] += float(np.vdot(tau, tau))
        monitor.check_safety(t, follower_arrays()[2], platform.data)

    def policy_hook(frame):
        features.append(task.features(platform.model, platform.data))
        if guided is not None:
            # a_tele: the operator's mean command over the period just ended.
            last = session.frames[-2] if len(session.frames) > 1 else frame
            obs = observation_vector(frame.leader, frame.follower, features[-1])
            out = guided.policy_tick(frame.t, obs, action_vector(last.command))
            for key, value in zip(
                ASSIST_FEATURES,
                (
                    out.q_norm,
                    out.g,
                    out.a_assist,
                    np.concatenate([out.dq_des[s] for s in SIDES]),
                    np.concatenate([guided.guidance.tau[s] for s in SIDES]),
                ),
                strict=True,
            ):
                assist_log[key].append(np.array(value, dtype=float))
        return monitor.check(frame.t, platform.data) is not None

    session.servo_hooks.append(operator_hook)
    session.policy_hooks.append(policy_hook)
    session.run(task.time_limit + 0.5)
    outcome = monitor.outcome or Outcome(False, "timeout", session.t, session.t)
    frames = _stack(session, features)
    if guided is not None:
        n = len(frames["timestamp"])
        frames.update({k: np.array(v[:n]) for k, v in assist_log.items()})
    hand_effort = float("nan") if is_intent else effort["sum"] * platform.dt
    return Episode(
        task.name,
        method,
        params.skill,
        seed,
        params,
        outcome,
        frames,
        hand_effort,
        exploration,
    )


_MODELS: dict[str, NumpyModel] = {}


def _load_model(path: Path | str | NumpyModel | None, task: Task) -> NumpyModel | None:
    """The checkpoint at ``path`` (read once per process) or a model already in memory,
    refused unless it reads this task's observation and writes the platform's action."""
    if path is None:
        return None
    if not isinstance(path, (str, Path)):
        model = path  # anything with NumpyModel's evaluate, sizes and calibration
    else:
        key = str(Path(path).resolve())
        if key not in _MODELS:
            _MODELS[key] = NumpyModel.load(path)
        model = _MODELS[key]
    wanted = (len(state_names()) + len(task.feature_names()), len(action_names()))
    if (model.obs_dim, model.act_dim) != wanted:
        raise ValueError(
            f"model {path} reads {model.obs_dim} observation and {model.act_dim} action "
            f"values, but {task.name} gives {wanted[0]} and {wanted[1]}: it was trained on "
            "another task or an older observation layout; train it again on this task's data"
        )
    return model


def _session(
    platform: SimPlatform,
    method: str,
    vr: VRConfig,
    rng,
    model: NumpyModel | None = None,
    guidance: GuidanceConfig = GuidanceConfig(),
) -> Session:
    if method in ASSIST_METHODS:
        base, fixed_g = ASSIST_METHODS[method]
        session = make_sim_session(base, platform=platform)[1]
        config = replace(
            guidance,
            dt_pi=session.config.policy_dt,
            dt_s=platform.dt,
            fixed_g=fixed_g if fixed_g is not None else guidance.fixed_g,
        )
        gains = {s: platform.couplings[s].gain for s in SIDES}
        engine = Guidance(model, config, action_slices(), gains)
        kind = Blend if method == "blend" else Guided
        session.method = kind(session.method, engine, platform.dt, name=method)
        return session
    if method in LEADER_METHODS:
        return make_sim_session(method, platform=platform)[1]
    q_home = {s: platform.couplings[s].to_leader(XARM7_HOME) for s in SIDES}
    device = IntentTeleoperator(
        platform.couplings, q_home, platform.dt, vr=vr if method == "vr" else None, rng=rng
    )

    def advance():  # no leader world to step
        device.advance()
        platform.step_followers()

    return Session(
        robot=platform.robot(),
        teleop=device,
        method=TeleopMethod(),
        couplings=platform.couplings,
        advance=advance,
        config=SessionConfig(servo_dt=platform.dt),
    )


def _stack(session: Session, features: list[np.ndarray]) -> dict[str, np.ndarray]:
    frames = session.frames
    out = {"timestamp": np.array([f.t for f in frames])}
    for group, attr in (
        ("leader", "leader"),
        ("follower", "follower"),
        ("action", "command"),
        ("leader_torque", "leader_torque"),
    ):
        for key in getattr(frames[0], attr):
            out[f"{group}.{key}"] = np.array([getattr(f, attr)[key] for f in frames])
    out["environment_state"] = np.array(features[: len(frames)])
    return out
