"""The value-gradient direction moves each tool the way the value rises, with the parts
its hand holds, and asks nothing where the value is flat."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from teleguide.arms import SIDES
from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.goal_frames import quat_matrix
from teleguide.data.schema import CONTACT, ENVIRONMENT, STATE, action_slices, state_names
from teleguide.errors import ConfigError
from teleguide.learn.export import GoalValue
from teleguide.learn.value_gradient import DIRECTION, ValueGradient
from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.tasks import get_task

KEYS = (STATE, ENVIRONMENT, CONTACT)
NAMES = get_task("peg_insert").feature_names()
N_STATE = len(state_names())
BASES = {"left": np.array([0.0, 0.35, 0.75]), "right": np.array([0.0, -0.35, 0.75])}
GAINS = {s: np.ones(7) for s in SIDES}
KIN = ArmKinematics()


class OffsetValue:
    """A stand-in critic whose value falls with the peg's lateral offset from the hole, as
    read in the socket's frame (``peg@socket``), or with anything ``value`` computes."""

    calibration = None
    warning = None
    observation_keys = KEYS
    directions = ("actor",)
    act_dim = 16

    def __init__(self, value=None):
        self.obs_dim = N_STATE + len(NAMES) + 14
        at = [N_STATE + NAMES.index(f"peg@socket.{a}") for a in "xy"]
        self.value = value or (lambda s: -np.square(s[:, at]).sum(1))

    def evaluate(self, s, a, failure=True, direction="actor"):
        p = np.full(len(s), 0.5) if failure else None
        return self.value(np.asarray(s)), p, np.asarray(a, float)


def _state(offset_xy=(0.012, -0.008), closed=1.0) -> np.ndarray:
    """Both arms at home, the peg hanging 6 cm under the right tool and the socket 10 cm
    under the left, the peg read ``offset_xy`` (m, socket frame) off the hole (the arms
    at home are far apart: the stand-in reads only the goal-frame entries)."""
    s = np.zeros(N_STATE + len(NAMES) + 14)
    names = state_names()
    env = s[N_STATE : N_STATE + len(NAMES)]
    tools = {side: KIN.fk(XARM7_HOME)[0] + BASES[side] for side in SIDES}
    for side in SIDES:
        for j in range(7):
            s[names.index(f"{side}_joint{j + 1}.pos")] = XARM7_HOME[j]
            s[names.index(f"{side}_leader_joint{j + 1}.pos")] = XARM7_HOME[j]
        s[names.index(f"{side}_gripper.pos")] = closed
    yaw = 0.4
    socket_q = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    socket, peg = tools["left"] - [0, 0, 0.10], tools["right"] - [0, 0, 0.06]
    values = {"socket": socket, "peg": peg}
    for body, pos in values.items():
        for a, v in zip("xyz", pos, strict=True):
            env[NAMES.index(f"{body}.{a}")] = v
        env[NAMES.index(f"{body}.qw")] = 1.0
    for a, v in zip("wxyz", socket_q, strict=True):
        env[NAMES.index(f"socket.q{a}")] = v
    for a, v in zip("xyz", [*offset_xy, 0.02], strict=True):
        env[NAMES.index(f"peg@socket.{a}")] = v
    env[NAMES.index("peg@socket.qw")] = 1.0
    return s


def _direction(value=None, **changes) -> ValueGradient:
    """The direction on the stand-in critic's ``Q~``, vertical included unless changed."""
    base = GuidanceConfig(direction=DIRECTION, gradient_value="q", gradient_vertical=True)
    config = replace(base, **changes)
    return ValueGradient(OffsetValue(value), NAMES, BASES, GAINS, config, KIN)


def _peg_velocity(correction: np.ndarray) -> np.ndarray:
    """The peg's velocity relative to the socket that a joint correction gives."""
    j = {side: KIN.jacobian(XARM7_HOME)[:3] for side in SIDES}
    sl = action_slices()
    return j["right"] @ correction[sl["right"]] - j["left"] @ correction[sl["left"]]


@pytest.mark.parametrize("offset", [(0.012, -0.008), (-0.02, 0.0), (0.0, 0.005)])
def test_the_correction_closes_the_offset_the_value_reads(offset):
    direction = _direction()
    s = _state(offset)
    a = np.zeros((1, 16))
    q, _, suggested = direction.evaluate(s[None], a, direction=DIRECTION)
    v = _peg_velocity(suggested[0] - a[0])
    socket_q = s[N_STATE + np.array([NAMES.index(f"socket.q{c}") for c in "wxyz"])]
    wanted = -(quat_matrix(socket_q) @ [*offset, 0.0])  # back toward the hole, in the world
    cosine = v[:2] @ wanted[:2] / (np.linalg.norm(v[:2]) * np.linalg.norm(wanted[:2]))
    assert cosine > 0.99
    # Each tool is capped at gradient_cap; both move, so the part at up to twice that.
    assert np.linalg.norm(v) <= 2 * GuidanceConfig().gradient_cap + 1e-9
    np.testing.assert_allclose(q, OffsetValue().value(s[None]))


def test_the_other_directions_pass_through():
    direction = _direction()
    s, a = _state()[None], np.ones((1, 16))
    assert direction.directions == ("actor", DIRECTION)
    np.testing.assert_allclose(direction.evaluate(s, a, direction="actor")[2], a)


def test_with_open_grippers_the_tools_move_nothing_the_value_reads():
    direction = _direction()
    correction = direction.correction(_state(closed=0.0), np.zeros(16))
    np.testing.assert_array_equal(correction, 0.0)


def test_a_flat_value_asks_for_no_correction():
    direction = _direction(value=lambda s: np.zeros(len(s)))
    np.testing.assert_array_equal(direction.correction(_state(), np.zeros(16)), 0.0)


def test_a_non_finite_value_asks_for_no_correction():
    direction = _direction(value=lambda s: np.full(len(s), np.nan))
    np.testing.assert_array_equal(direction.correction(_state(), np.zeros(16)), 0.0)


def test_a_model_without_object_features_is_refused():
    model = OffsetValue()
    model.observation_keys = (STATE, CONTACT)
    with pytest.raises(ConfigError, match="environment_state"):
        ValueGradient(model, NAMES, BASES, GAINS, GuidanceConfig(), KIN)


@pytest.mark.parametrize("field", ["gradient_step", "gradient_cap", "gradient_saturation"])
def test_the_gradients_settings_are_checked(field):
    with pytest.raises(ConfigError, match=field):
        GuidanceConfig(**{field: 0.0})
    with pytest.raises(ConfigError, match="gradient value"):
        GuidanceConfig(gradient_value="other")


def test_without_the_vertical_the_tools_move_across_only():
    lifted = lambda s: s[:, N_STATE + NAMES.index("peg@socket.z")] * 10.0  # noqa: E731
    direction = _direction(value=lifted, gradient_vertical=False)
    assert not direction.correction(_state(), np.zeros(16)).any()  # the value rose only upward
    upward = _direction(value=lifted)
    assert upward.correction(_state(), np.zeros(16)).any()


def _offset_goal_value(inputs: list[int]) -> GoalValue:
    """A one-member goal value whose logit falls with the peg's offset across the hole:
    SiLU(u) + SiLU(-u) = u tanh(u / 2) grows with |u|, for u the first two inputs."""
    n = len(inputs)
    first = np.zeros((4, n))
    first[0, 0], first[1, 0], first[2, 1], first[3, 1] = 1.0, -1.0, 1.0, -1.0
    w = {
        "mean": np.zeros(n),
        "std": np.full(n, 0.01),
        "net0.0.weight": first,
        "net0.0.bias": np.zeros(4),
        "net0.2.weight": np.eye(4),
        "net0.2.bias": np.zeros(4),
        "net0.4.weight": -np.ones((1, 4)),
        "net0.4.bias": np.array([3.0]),
    }
    return GoalValue(w, inputs, radius=0.5)


def _goal_direction(**changes) -> tuple[ValueGradient, GoalValue]:
    inputs = [N_STATE + NAMES.index(f"peg@socket.{a}") for a in "xyz"]
    goal = _offset_goal_value(inputs)
    config = replace(GuidanceConfig(direction=DIRECTION), gradient_value="goal", **changes)
    return ValueGradient(OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal), goal


@pytest.mark.parametrize("vertical", [False, True])
@pytest.mark.parametrize("offset", [(0.012, -0.008), (-0.02, 0.004)])
def test_the_goal_values_slope_closes_the_offset(offset, vertical):
    direction, goal = _goal_direction(gradient_vertical=vertical)
    s, a = _state(offset), np.zeros(16)
    _, _, gradients, correction = direction.step(s, a)
    # The slope is the central difference over the consistent displacements (joints and
    # all: the goal value reads none of them).
    jacobians = {side: direction._tool(s[direction._follower[side]], side) for side in SIDES}
    steps = direction._steps(s, jacobians, joints=True)
    h = GuidanceConfig().gradient_step
    numeric = (goal.success(s + h * steps) - goal.success(s - h * steps)) / (2 * h)
    if not vertical:  # across only: the vertical slope is not measured, and reads 0
        numeric = numeric * np.tile([1.0, 1.0, 0.0], len(SIDES))
    # The goal value's own path builds its displaced inputs alone: the same numbers.
    assert np.array_equal(np.concatenate([gradients[side] for side in SIDES]), numeric)
    v = _peg_velocity(correction)
    socket_q = s[N_STATE + np.array([NAMES.index(f"socket.q{c}") for c in "wxyz"])]
    wanted = -(quat_matrix(socket_q) @ [*offset, 0.0])
    assert v[:2] @ wanted[:2] / (np.linalg.norm(v[:2]) * np.linalg.norm(wanted[:2])) > 0.99


def test_the_goal_value_asks_nothing_outside_where_it_was_fitted():
    direction, _ = _goal_direction()
    far = _state((0.4, 0.4))
    _, _, gradients, correction = direction.step(far, np.zeros(16))
    assert gradients == {} and not correction.any()


def test_a_carried_cup_counts_as_held_though_its_hand_is_half_open():
    """The cup held across its width leaves the gripper about 0.4 closed: below the 0.5
    once used, above GRIPPER_CLOSED (with 0.5 no goal-value correction on cup moved)."""
    from teleguide.learn.value_gradient import GRIPPER_CLOSED
    from teleguide.sim.episode import episode_frames
    from teleguide.sim.rollout import run_episode

    frames = episode_frames(run_episode("cup_handover", "factr", "expert", 5))
    names = get_task("cup_handover").feature_names()
    z = frames[ENVIRONMENT][:, names.index("cup.z")]
    lifted = z > z[0] + 0.03  # carried, not resting on the table
    grips = [frames[STATE][:, state_names().index(f"{s}_gripper.pos")] for s in SIDES]
    holding = np.max(grips, axis=0)[lifted]  # the closure of the hand that carries it
    assert lifted.sum() > 50
    assert GRIPPER_CLOSED < np.median(holding) < 0.5


def _height_goal_value(inputs: list[int], slope: float) -> GoalValue:
    """A one-member goal value that rises (``slope`` > 0) or falls with the peg's height
    over the hole, and reads nothing across."""
    n = len(inputs)
    first = np.zeros((1, n))
    first[0, 2] = slope
    w = {
        "mean": np.array([0.0, 0.0, 0.02]),  # the state's height: the slope is SiLU'(0)'s
        "std": np.full(n, 0.01),
        "net0.0.weight": first,
        "net0.0.bias": np.zeros(1),
        "net0.2.weight": np.eye(1),
        "net0.2.bias": np.zeros(1),
        "net0.4.weight": np.ones((1, 1)),
        "net0.4.bias": np.array([0.0]),
    }
    return GoalValue(w, inputs, radius=0.5)


@pytest.mark.parametrize("slope", [1.0, -1.0])
@pytest.mark.parametrize("hold_back", [False, True])
def test_hold_back_keeps_the_vertical_part_only_where_it_points_up(slope, hold_back):
    """Across only, the correction has no vertical part; holding back, it has one where
    the value rises as the peg goes up (going down would lose), and none where it rises
    as the peg goes down: going in stays the operator's."""
    inputs = [N_STATE + NAMES.index(f"peg@socket.{a}") for a in "xyz"]
    config = replace(
        GuidanceConfig(direction=DIRECTION), gradient_value="goal", gradient_hold_back=hold_back
    )
    goal = _height_goal_value(inputs, slope)
    direction = ValueGradient(OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal)
    _, _, gradients, correction = direction.step(_state((0.0, 0.0)), np.zeros(16))
    if hold_back:  # the vertical slope is measured (across only, it is not, and reads 0)
        assert gradients["right"][2] * slope > 0
    else:
        assert gradients["right"][2] == 0.0
    v = _peg_velocity(correction)
    if hold_back and slope > 0:
        assert v[2] > 1e-3 and abs(v[2]) > 10 * np.linalg.norm(v[:2])
    else:
        assert np.linalg.norm(v) < 1e-9


def _near_direction(
    near_value: str = "offset", present: bool = True, memory: float = 0.0
) -> ValueGradient:
    """The default direction across, holding back by a near-term value that falls with
    the peg's offset from the hole (``"offset"``) or with its height alone (``"height"``)."""
    inputs = [N_STATE + NAMES.index(f"peg@socket.{a}") for a in "xyz"]
    config = replace(
        GuidanceConfig(direction=DIRECTION),
        gradient_hold_back=True,
        hold_back_value="near",
        hold_back_memory_s=memory,
    )
    goal = _offset_goal_value(inputs)
    near = _offset_goal_value(inputs) if near_value == "offset" else _height_goal_value(inputs, 3.0)
    return ValueGradient(
        OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal, near if present else None
    )


@pytest.mark.parametrize(
    ("near_value", "offset", "held_back"),
    [
        ("offset", (0.03, -0.02), True),
        ("offset", (0.0, 0.0), False),
        ("height", (0.0, 0.0), False),
    ],
)
def test_the_near_term_value_holds_a_misaligned_part_back(near_value, offset, held_back):
    """Misaligned, where a move across would make a failure soon less likely, the peg is
    held back: the hand holding it rises and the hand holding the socket sinks, sharing
    the cap. On the hole's axis, or where only the height matters, nothing vertical."""
    direction = _near_direction(near_value)
    correction = direction.correction(_state(offset), np.zeros(16))
    j = KIN.jacobian(XARM7_HOME)[:3]
    sl = action_slices()
    right, left = j @ correction[sl["right"]], j @ correction[sl["left"]]
    if held_back:
        cap = GuidanceConfig().gradient_cap
        assert right[2] == pytest.approx(cap / 2, rel=1e-3)  # a gain of 0.19: past saturation
        assert left[2] == pytest.approx(-right[2], rel=1e-6)
    else:
        assert abs(right[2]) < 1e-9 and abs(left[2]) < 1e-9


def test_holding_back_by_the_near_term_value_needs_one():
    with pytest.raises(ConfigError, match=r"near_value\.safetensors"):
        _near_direction(present=False)


def test_a_hold_back_with_memory_outlasts_the_tick_that_asked_for_it():
    """Held back at a misaligned frame, then on the hole's axis: with memory the rise
    decays by exp(-dt_pi / memory) a tick; without, it stops at once."""
    j, sl = KIN.jacobian(XARM7_HOME)[:3], action_slices()
    rises = {}
    for memory in (0.0, 0.5):
        direction = _near_direction(memory=memory)
        ticks = [_state((0.03, -0.02)), _state((0.0, 0.0)), _state((0.0, 0.0))]
        rises[memory] = [(j @ direction.correction(s, np.zeros(16))[sl["right"]])[2] for s in ticks]
    cap, decay = GuidanceConfig().gradient_cap, np.exp(-GuidanceConfig().dt_pi / 0.5)
    assert rises[0.0][0] == pytest.approx(cap / 2, rel=1e-3) and rises[0.0][1:] == [0.0, 0.0]
    np.testing.assert_allclose(rises[0.5], np.array([1, decay, decay**2]) * cap / 2, rtol=1e-4)
