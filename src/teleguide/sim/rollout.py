"""One seeded episode: a task, a simulated operator, a method, and the monitor.

Everything random in an episode (initial state, the operator drawn from the
population, perception noise, tremor, VR jitter) comes from one seed, so the same seed
gives the same trajectory; and for a given seed the operator and the initial state are
the same under every method. How a method is built comes from its row of
:data:`teleguide.teleop.registry.METHODS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from teleguide.arms import SIDES
from teleguide.assist.guidance import Guidance, GuidanceConfig
from teleguide.assist.model import AssistModel
from teleguide.data.columns import stack_frames
from teleguide.data.history import LiveObservation
from teleguide.data.schema import (
    ASSIST_FEATURES,
    ENVIRONMENT,
    STATE,
    action_slices,
    action_vector,
    check_model_fits,
)
from teleguide.errors import ConfigError
from teleguide.learn.export import NumpyModel
from teleguide.learn.lookahead import DIRECTION as LOOKAHEAD
from teleguide.learn.lookahead import Lookahead
from teleguide.learn.takeover import DIRECTION as TAKEOVER
from teleguide.learn.takeover import Takeover
from teleguide.learn.value_gradient import DIRECTION, ValueGradient
from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.backend import (
    PlatformConfig,
    SimFollowerPair,
    SimLeaderPair,
    SimPlatform,
    make_sim_session,
)
from teleguide.sim.cameras import CameraConfig, CameraRenderer
from teleguide.sim.episode import Episode
from teleguide.sim.hand import HandImpedance, HandRows, Hands
from teleguide.sim.intervention import InterventionConfig, Watcher
from teleguide.sim.monitor import Monitor, Outcome, SafetyLimits
from teleguide.sim.operator import ArmOperator, OperatorParams, sample_operator
from teleguide.sim.scene import SceneConfig, build_follower_scene
from teleguide.sim.tasks import get_task
from teleguide.sim.tasks.base import DOWN_Y, Task
from teleguide.teleop.intent import IntentTeleoperator, VRConfig
from teleguide.teleop.methods import Blend, ExplorationConfig, Exploring, Guided, TeleopMethod
from teleguide.teleop.registry import MethodSpec, get_method
from teleguide.teleop.session import Frame, Session, SessionConfig

OBSERVE_PERIOD = 0.02  # s, the operator's eyes (a 50 Hz camera feed)
TRIGGER_SQUEEZE = 0.2  # Nm on the trigger for a full squeeze


_PLATFORMS: dict[str, SimPlatform] = {}  # compiled worlds, reused across episodes
_RENDERERS: dict[tuple[int, CameraConfig], CameraRenderer] = {}  # one GL context each


def platform_key(task: str, scene: SceneConfig) -> str:
    """What a compiled platform is reused by: its task and scene."""
    return f"{task}:{hash(scene)}"


def build_platform(task: Task, scene: SceneConfig) -> SimPlatform:
    """Both worlds of ``task`` in ``scene``, compiled."""
    follower = build_follower_scene(scene, add_objects=task.add_objects)
    return SimPlatform(PlatformConfig(scene=scene), follower_scene=follower)


def _platform(task: Task, scene: SceneConfig) -> SimPlatform:
    """One compiled platform per task, scene and process, reset for every episode."""
    key = platform_key(task.name, scene)
    if key not in _PLATFORMS:
        _PLATFORMS[key] = build_platform(task, scene)
    return _PLATFORMS[key]


def _renderer(platform: SimPlatform, cameras: CameraConfig) -> CameraRenderer | None:
    """The cameras' renderer of a platform (None without cameras), made once per process:
    a GL context and the model's textures are slow to set up, fast to reuse."""
    if not cameras.cameras:
        return None
    key = (id(platform.model), cameras)
    if key not in _RENDERERS:
        _RENDERERS[key] = CameraRenderer(platform.model, cameras)
    return _RENDERERS[key]


def squared_norms(torques: np.ndarray) -> np.ndarray:
    """Each slot's sum of squares of its (arm, joint) torques, for a leading slot axis:
    one reduction per slot, the same for a lone episode as for a batch."""
    return np.square(torques).reshape(len(torques), -1).sum(axis=1)


def episode_rngs(seed: int) -> dict[str, np.random.Generator]:
    """Independent streams for each random part of an episode, from one seed."""
    # Appending a name keeps the earlier streams: a child depends only on its index.
    names: tuple[str, ...] = ("init", "operator", "left", "right", "device", "explore")
    names += ("watcher", "watcher_left", "watcher_right")  # an intervention's second person
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {n: np.random.default_rng(c) for n, c in zip(names, children, strict=True)}


class EpisodeRun:
    """One episode in progress: the platform reset to the seed's initial state, the
    operator's two hands, the method's session and the monitor, with the two hooks the
    session loop calls (:meth:`servo_hook` every servo tick, :meth:`policy_hook` every
    policy tick). :meth:`run` runs it once."""

    def __init__(
        self,
        task: Task,
        spec: MethodSpec,
        skill: str,
        seed: int,
        scene: SceneConfig,
        limits: SafetyLimits,
        vr: VRConfig,
        model: AssistModel | None,
        guidance: GuidanceConfig,
        exploration: ExplorationConfig,
        cue_yield: float = 0.0,
        time_limit: float | None = None,
        cameras: CameraConfig = CameraConfig(),
        intervention: InterventionConfig | None = None,
        platform: SimPlatform | None = None,
        hand_rows: HandRows | None = None,
        slot: int = 0,
    ) -> None:
        self.task, self.spec, self.seed, self.exploration = task, spec, seed, exploration
        # The process's compiled platform for this task, unless the caller brings one (a
        # batch of episodes in lockstep needs one world pair per episode).
        platform = self.platform = platform or _platform(task, scene)
        self.renderer = _renderer(platform, cameras)
        self.images: dict[str, list[np.ndarray]] = {c: [] for c in cameras.cameras}
        rngs = episode_rngs(seed)
        self.params = sample_operator(skill, int(rngs["operator"].integers(2**31)))
        if cue_yield:
            self.params = replace(self.params, cue_yield=cue_yield)
        platform.set_hand_mass(self.params.hand_mass)  # before the reset computes with it
        platform.reset()
        task.randomize(platform.model, platform.data, rngs["init"])
        mujoco.mj_forward(platform.model, platform.data)
        platform.contact.update(platform.data)
        if model is not None and spec.assist is not None:
            model = with_direction(model, task, spec.guidance_for(guidance), scene)
        self.session = _session(platform, spec, vr, rngs["device"], model, guidance)
        self.guided = self.session.method if isinstance(self.session.method, Guided) else None
        # What the model's observation is made of (without a model, guidance ignores it).
        self._observe = LiveObservation(
            model.observation_keys if model is not None else (STATE, ENVIRONMENT)
        )
        if exploration.std > 0:
            config = replace(exploration, servo_dt=platform.dt)
            self.session.method = Exploring(self.session.method, config, rngs["explore"])
        kin = ArmKinematics(scene.follower)
        # The operator's hands keep their servo-rate state in row ``slot`` of ``hand_rows``
        # where a batch in lockstep shares one store (a store of their own otherwise).
        self.hands = self._hands(self.params, [rngs[s] for s in SIDES], kin, hand_rows, slot)
        self.novice = self.hands  # the operator's own hands, whoever holds the leaders
        # A second person who may take the leaders over (collection only).
        self.watcher: Watcher | None = None
        if intervention is not None:
            if not spec.has_leader:
                raise ConfigError(f"{spec.name} has no leaders for a watcher to take over")
            seed_of = int(rngs["watcher"].integers(2**31))
            watching = sample_operator(intervention.watcher, seed_of)
            streams = [rngs[f"watcher_{s}"] for s in SIDES]
            self.watcher = Watcher(intervention, self._hands(watching, streams, kin))
        self.intervening: list[bool] = []  # per policy frame, whether the watcher acted
        self.monitor = Monitor(task, platform.model, scene, limits, time_limit)
        self.observe_every = max(1, round(OBSERVE_PERIOD / platform.dt))
        self.ticks = 0
        self.effort = 0.0  # sum over servo ticks of |tau_hand|^2, both hands
        self.features: list[np.ndarray] = []  # the task's object features, per frame
        self.assist_log: dict[str, list[np.ndarray]] = {k: [] for k in ASSIST_FEATURES}
        self._squeeze = np.zeros(len(SIDES))
        self._tcp_sites = [(s, platform.model.site(f"{s}_tcp").id) for s in SIDES]
        robot, teleop = self.session.robot, self.session.teleop
        if not isinstance(robot, SimFollowerPair) or not isinstance(
            teleop, (SimLeaderPair, IntentTeleoperator)
        ):
            raise TypeError("an episode runs on the simulated followers and leaders")
        self._follower_arrays = robot.joint_arrays
        # Without a leader the hands set an intent; with one they push it.
        self._intent = teleop if isinstance(teleop, IntentTeleoperator) else None
        self._leaders = teleop if isinstance(teleop, SimLeaderPair) else None

    def _hands(
        self,
        params: OperatorParams,
        rngs: list[np.random.Generator],
        kin: ArmKinematics,
        rows: HandRows | None = None,
        slot: int = 0,
    ) -> Hands:
        """One person's two hands, following the task's script through their own eyes,
        with ``params``' impedance on the leaders where there are leaders."""
        platform = self.platform
        progress: dict[str, int] = {}  # script progress, shared by the two hands
        script = self.task.script()
        arms = [
            ArmOperator(
                params=params,
                script=script[s],
                coupling=platform.couplings[s],
                kinematics=kin,
                base_pos=platform.model.body(f"{s}_mount").pos.copy(),
                tool_rot=DOWN_Y,
                rng=rng,
                progress=progress,
                side=s,
            )
            for s, rng in zip(SIDES, rngs, strict=True)
        ]
        impedance = (
            HandImpedance.on_leaders(self.platform, [params] * len(SIDES))
            if self.spec.has_leader
            else None
        )
        return Hands(arms, impedance=impedance, rows=rows, slot=slot)

    def look(self, t: float) -> None:
        """Every ``OBSERVE_PERIOD`` (counted in servo ticks), the operator looks at the
        scene; a watcher looks too, and takes the leaders over or hands them back."""
        platform = self.platform
        if self.ticks % self.observe_every == 0:
            seen = self.task.objects(platform.model, platform.data)
            people = [self.novice.arms]  # the operator's eyes, whoever holds the leaders
            if self.watcher is not None:
                people.append(self.watcher.arms)
            for arms in people:
                for arm, (s, site) in zip(arms, self._tcp_sites, strict=True):
                    arm.observe(t, {**seen, f"{s}_tcp": platform.data.site_xpos[site].copy()})
            if self.watcher is not None and self._leaders is not None and self.hands.started:
                q_l = self._leaders.joint_arrays()[0].copy()
                self.hands = self.watcher.judge(t, self.novice, q_l)
        self.ticks += 1

    def servo_hook(self, t: float, leader, follower) -> None:
        """The operator looks (:meth:`look`) and moves; the e-stop check."""
        self.look(t)
        platform = self.platform
        if self._intent is not None:  # nothing to feel: no leader under the hand
            if not self.hands.started:
                self.hands.start(np.stack([leader[f"{s}_joint.pos"] for s in SIDES]))
            for s, q, arm in zip(SIDES, self.hands.intention(t), self.hands.arms, strict=True):
                self._intent.set_intent(s, q, arm.grip)
        elif self._leaders is not None:
            tau = self.hands.torque(t, *self._leaders.joint_arrays())
            for i, arm in enumerate(self.hands.arms):
                self._squeeze[i] = TRIGGER_SQUEEZE * arm.grip
            self._leaders.set_hand_torques(tau, self._squeeze)
            self.effort += float(squared_norms(tau[None])[0])
        self.monitor.check_safety(t, self._follower_arrays()[2], platform.data)

    def policy_hook(self, frame: Frame) -> bool:
        """Record the task features (and camera images), run the assistance's policy
        tick, check the task; True ends the episode."""
        platform = self.platform
        self.features.append(self.task.features(platform.model, platform.data))
        if self.watcher is not None:
            self.intervening.append(self.watcher.acting)
        if self.renderer is not None:  # what the cameras see of the state the features saw
            for camera, image in self.renderer.render(platform.data).items():
                self.images[camera].append(image)
        if self.guided is not None:
            # a_tele: the operator's mean command over the period just ended.
            frames = self.session.frames
            last = frames[-2] if len(frames) > 1 else frame
            environment = self.features[-1]
            obs = self._observe(
                frame.t, frame.leader, frame.follower, environment, frame.precursors
            )
            out = self.guided.policy_tick(frame.t, obs, action_vector(last.command))
            tau = self.guided.guidance.tau
            values = (
                out.q_norm,
                out.g,
                out.a_assist,
                np.concatenate([out.dq_des[s] for s in SIDES]),
                np.concatenate([tau[s] for s in SIDES]),
            )
            for key, value in zip(ASSIST_FEATURES, values, strict=True):
                self.assist_log[key].append(np.array(value, dtype=float))
        if self.monitor.check(frame.t, platform.data) is not None:
            return True
        for arm in self.hands.arms:
            if arm.gave_up_at is not None:
                self.monitor.give_up(frame.t, arm.gave_up_cause)
                return True
        return False

    def run(self) -> Episode:
        """Run to success, failure or time-out (once: the platform is the episode's)."""
        if self.servo_hook in self.session.servo_hooks:
            raise RuntimeError("an EpisodeRun runs once; make a new one for another episode")
        session = self.session
        session.servo_hooks.append(self.servo_hook)
        session.policy_hooks.append(self.policy_hook)
        session.run(self.duration)
        return self.finish()

    @property
    def duration(self) -> float:
        """How long (s) the episode runs at most: its time limit, and half a second for
        the policy tick that notices it."""
        return self.monitor.time_limit + 0.5

    def finish(self) -> Episode:
        """The episode, from the session's frames, once its loop has ended."""
        session = self.session
        timeout = Outcome(success=False, cause="timeout", time=session.t, event_time=session.t)
        outcome = self.monitor.outcome or timeout
        frames = _stack(session, self.features)
        n = len(frames["timestamp"])
        if self.guided is not None:
            frames.update({k: np.array(v[:n]) for k, v in self.assist_log.items()})
        frames.update({f"images.{c}": np.stack(v[:n]) for c, v in self.images.items()})
        if self.watcher is not None:
            frames["intervention"] = np.array(self.intervening[:n], dtype=bool)
        return Episode(
            task=self.task.name,
            method=self.spec.name,
            skill=self.params.skill,
            seed=self.seed,
            operator=self.params,
            outcome=outcome,
            frames=frames,
            operator_effort=self.effort * self.platform.dt if self.spec.has_leader else None,
            exploration=self.exploration,
            attempts=1 + sum(arm.retries for arm in self.hands.arms),
            takeovers=None if self.watcher is None else self.watcher.takeovers,
        )


def run_episode(
    task_name: str,
    method: str,
    skill: str,
    seed: int,
    scene: SceneConfig = SceneConfig(),
    limits: SafetyLimits = SafetyLimits(),
    vr: VRConfig = VRConfig(),
    model: Path | str | AssistModel | None = None,
    guidance: GuidanceConfig = GuidanceConfig(),
    exploration: ExplorationConfig = ExplorationConfig(),
    cue_yield: float = 0.0,
    time_limit: float | None = None,
    setup: Callable[[EpisodeRun], None] | None = None,
    cameras: CameraConfig = CameraConfig(),
    goal_shift: tuple[float, float] = (0.0, 0.0),
    intervention: InterventionConfig | None = None,
) -> Episode:
    """Run one episode to success, failure or time-out; assisted methods use ``model``, a
    checkpoint directory or a loaded model (no model: they render no guidance). An
    ``exploration`` with ``std > 0`` adds exploration torque on the leaders (for data
    collection; the methods under evaluation run without it). ``cue_yield`` > 0 gives
    every operator that share per second of yielding to a felt cue (a population for a
    sensitivity study; 0, the presets' value, leaves them as drawn). ``time_limit`` (s)
    replaces the task's 30 s (the data episodes') for an evaluation protocol. ``setup``
    is called with the episode before it runs, for an experiment that changes or watches
    it (an operator's misjudgement set by hand, a servo hook). ``cameras`` renders those
    cameras at every policy frame into the episode's ``images.<camera>`` streams.
    ``goal_shift`` (m, world x and y) places the goal that far from where the task puts it
    (``Task.goal_shift``: the diagnostics' shifted-goal split; zero everywhere else).
    ``intervention`` sets a second person watching who takes the leaders over when the
    episode goes wrong (:mod:`teleguide.sim.intervention`; collection only)."""
    args = EpisodeArgs(
        task=task_name,
        method=method,
        skill=skill,
        seed=seed,
        scene=scene,
        limits=limits,
        vr=vr,
        model=model,
        guidance=guidance,
        exploration=exploration,
        cue_yield=cue_yield,
        time_limit=time_limit,
        cameras=cameras,
        goal_shift=goal_shift,
        intervention=intervention,
    )
    run = args.build()
    if setup is not None:
        setup(run)
    return run.run()


@dataclass(frozen=True)
class EpisodeArgs:
    """One episode's arguments, as :func:`run_episode` takes them (its docstring says
    what each means): what a batch in lockstep (:mod:`teleguide.sim.lockstep`) is given
    per episode."""

    task: str
    method: str
    skill: str
    seed: int
    scene: SceneConfig = SceneConfig()
    limits: SafetyLimits = SafetyLimits()
    vr: VRConfig = VRConfig()
    model: Path | str | AssistModel | None = None
    guidance: GuidanceConfig = GuidanceConfig()
    exploration: ExplorationConfig = ExplorationConfig()
    cue_yield: float = 0.0
    time_limit: float | None = None
    cameras: CameraConfig = CameraConfig()
    goal_shift: tuple[float, float] = (0.0, 0.0)
    intervention: InterventionConfig | None = None

    def build(
        self,
        platform: SimPlatform | None = None,
        hand_rows: HandRows | None = None,
        slot: int = 0,
    ) -> EpisodeRun:
        """The episode, ready to run (on ``platform`` and with its hands in row ``slot`` of
        ``hand_rows`` where given: see :class:`EpisodeRun`)."""
        spec = get_method(self.method)
        if self.exploration.std > 0 and not spec.has_leader:
            raise ConfigError(f"{self.method!r} has no leader arm to perturb")
        task = get_task(self.task, self.scene)
        shift = self.goal_shift
        task.goal_shift = (float(shift[0]), float(shift[1]))  # before it is placed
        loaded = load_model(self.model, task) if spec.needs_model else None
        return EpisodeRun(
            task=task,
            spec=spec,
            skill=self.skill,
            seed=self.seed,
            scene=self.scene,
            limits=self.limits,
            vr=self.vr,
            model=loaded,
            guidance=self.guidance,
            exploration=self.exploration,
            cue_yield=self.cue_yield,
            time_limit=self.time_limit,
            cameras=self.cameras,
            intervention=self.intervention,
            platform=platform,
            hand_rows=hand_rows,
            slot=slot,
        )


_MODELS: dict[str, NumpyModel] = {}


def load_model(path: Path | str | AssistModel | None, task: Task) -> AssistModel | None:
    """The checkpoint at ``path`` (read once per process) or a model already in memory,
    refused unless it reads this task's observation and writes the platform's action."""
    if path is None:
        return None
    if not isinstance(path, (str, Path)):
        model = path
    else:
        key = str(Path(path).resolve())
        if key not in _MODELS:
            _MODELS[key] = NumpyModel.load(path)
        model = _MODELS[key]
    check_model_fits(
        f"model {path}",
        model.observation_keys,
        model.obs_dim,
        model.act_dim,
        len(task.feature_names()),
        task.name,
    )
    return model


def with_direction(
    model: AssistModel, task: Task, config: GuidanceConfig, scene: SceneConfig = SceneConfig()
) -> AssistModel:
    """``model``, with the ``value_gradient``, ``model`` or ``intervention`` direction
    added where ``config`` takes it (they need the task's object features, the arms'
    bases and the couplings)."""
    if config.direction not in (DIRECTION, LOOKAHEAD, TAKEOVER):
        return model
    if config.direction in model.directions:
        return model
    platform = _platform(task, scene)  # compiled once per process
    bases = {
        side: np.array([scene.base_x, sign * scene.base_y, scene.table_height])
        for side, sign in zip(SIDES, (1.0, -1.0), strict=True)
    }
    gains = {s: platform.couplings[s].gain for s in SIDES}
    kinematics = ArmKinematics(scene.follower)
    goal = model.goal_value if isinstance(model, NumpyModel) else None
    names = task.feature_names()
    if config.direction == LOOKAHEAD:
        dynamics = model.dynamics if isinstance(model, NumpyModel) else None
        return Lookahead(model, names, bases, gains, config, kinematics, goal, dynamics)
    if config.direction == TAKEOVER:
        takeover = model.takeover if isinstance(model, NumpyModel) else None
        return Takeover(model, names, bases, gains, config, kinematics, goal, takeover)
    near = model.near_value if isinstance(model, NumpyModel) else None
    return ValueGradient(model, names, bases, gains, config, kinematics, goal, near)


def _session(
    platform: SimPlatform,
    spec: MethodSpec,
    vr: VRConfig,
    rng: np.random.Generator,
    model: AssistModel | None,
    guidance: GuidanceConfig,
) -> Session:
    """The session ``spec`` describes on ``platform``."""
    if spec.leader is not None:
        session = make_sim_session(spec.leader, platform=platform)[1]
        if spec.assist is None:
            return session
        config = replace(
            spec.guidance_for(guidance), dt_pi=session.config.policy_dt, dt_s=platform.dt
        )
        gains = {s: platform.couplings[s].gain for s in SIDES}
        engine = Guidance(model, config, action_slices(), gains)
        kind = Blend if spec.assist == "blend" else Guided
        session.method = kind(session.method, engine, platform.dt, name=spec.name)
        return session
    q_home = {s: platform.couplings[s].to_leader(XARM7_HOME) for s in SIDES}
    device = IntentTeleoperator(
        platform.couplings, q_home, platform.dt, vr=vr if spec.vr else None, rng=rng
    )

    def advance() -> None:  # no leader world to step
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
    return {**stack_frames(frames), "environment_state": np.array(features[: len(frames)])}
