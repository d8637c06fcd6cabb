"""Episode schema: what one teleoperation frame holds, as LeRobot features.

Per frame (the policy rate):

- ``observation.state``: per side, follower joint angles and velocities, gripper
  closure, leader joint angles and velocities, trigger closure (60 values);
- ``observation.environment_state``: the task's object features (poses); absent from
  a dataset of the real station, which has no object poses;
- ``observation.contact_torque``: the followers' contact-only joint torques;
- ``observation.leader_torque``: the torque rendered on the leaders;
- ``observation.contact_torque_peak`` and ``_rms``, ``observation.tracking_error_peak`` and
  ``_rms``: per joint, the peak magnitude and the RMS over the servo ticks of the policy
  period that ends at the frame (20 at 500 Hz and 25 fps, the frame's own reading the last)
  of the contact torque (Nm) and of the tracking error, the follower's angle less the one
  its leader asks for (rad): what happens between frames (:data:`PRECURSORS`);
- ``action``: per side, the follower joint-velocity command as issued (mean over the
  policy period the frame starts) and the gripper command (16 values);
- ``next.reward`` (+1 / -1 broadcast by outcome), ``next.done``, ``next.success``;
- ``observation.images.<camera>``: where a collection renders cameras, each one's
  frames as a LeRobot ``video`` feature (mp4 files, :mod:`teleguide.data.video`);
- ``intervention``: where a watching expert may take over (``collect --intervene``),
  whether it held the leaders at that frame, so that the command is its;
- LeRobot's ``timestamp``, ``frame_index``, ``episode_index``, ``index``, ``task_index``.

Per episode (columns of ``meta/episodes``): outcome, cause, failure frame (-1 for
none), task, method, operator skill, population and seed, and the operator's parameters.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.errors import CheckpointError

STATE = "observation.state"
ENVIRONMENT = "observation.environment_state"
CONTACT = "observation.contact_torque"
LEADER_TORQUE = "observation.leader_torque"
# Features with memory (teleguide.data.history), computed from the frames, never recorded.
ELAPSED = "observation.elapsed"
CONTACT_LOAD = "observation.contact_load"
ACTION = "action"
REWARD, DONE, SUCCESS = "next.reward", "next.done", "next.success"
IMAGES = "observation.images"  # prefix of the video features, one per camera
# Whether a watching expert, not the operator, held the leaders (an intervention).
INTERVENTION = "intervention"
# Servo-rate precursors: per frame, over the servo ticks of the period ending at it, the
# peak magnitude and the RMS of each joint's contact torque and tracking error. Feature ->
# (quantity, statistic); the session's ``Frame.precursors`` keys are
# ``<side>_joint.<quantity>_<statistic>`` and the dataset's entries
# ``<side>_joint<j>.<quantity>_<statistic>``.
PRECURSORS = {
    "observation.contact_torque_peak": ("tau_ext", "peak"),
    "observation.contact_torque_rms": ("tau_ext", "rms"),
    "observation.tracking_error_peak": ("tracking_error", "peak"),
    "observation.tracking_error_rms": ("tracking_error", "rms"),
}
INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def _joints(side: str, prefix: str, quantity: str) -> list[str]:
    return [f"{side}_{prefix}joint{j + 1}.{quantity}" for j in range(N_JOINTS)]


def state_names() -> list[str]:
    """Names of the ``observation.state`` entries, in order."""
    names = []
    for s in SIDES:
        names += _joints(s, "", "pos") + _joints(s, "", "vel") + [f"{s}_gripper.pos"]
        names += _joints(s, "leader_", "pos") + _joints(s, "leader_", "vel")
        names += [f"{s}_leader_trigger.pos"]
    return names


def action_names() -> list[str]:
    """Names of the ``action`` entries: velocity commands and gripper per side."""
    return [n for s in SIDES for n in [*_joints(s, "", "vel"), f"{s}_gripper.pos"]]


ASSIST_FEATURES = (
    "assist.q_norm",
    "assist.g",
    "assist.a_assist",
    "assist.dq_des",
    "assist.tau_guide",
)


def image_key(camera: str) -> str:
    """The video feature of one camera."""
    return f"{IMAGES}.{camera}"


def features(
    environment_names: list[str] | None,
    assisted: bool = False,
    videos: dict[str, dict] | None = None,
    intervention: bool = False,
    precursors: bool = False,
) -> dict[str, dict]:
    """LeRobot ``features`` of a teleguide dataset with these object feature names
    (None: no ``observation.environment_state`` feature at all, as on the real station,
    which knows no object poses); ``assisted`` adds what the assistance did at each
    frame (``assist.*``); ``videos`` adds video features (``observation.images.<camera>``
    -> :func:`teleguide.data.video.video_feature`); ``intervention`` adds whether a
    watching expert held the leaders at each frame (``intervention``); ``precursors``
    the servo-rate precursors (:data:`PRECURSORS`)."""

    def vector(names: list[str], dtype: str = "float32") -> dict:
        return {"dtype": dtype, "shape": [len(names)], "names": names}

    scalar = {"shape": [1], "names": None}
    extra = {}
    if assisted:
        leader_vel = [n for s in SIDES for n in _joints(s, "leader_", "vel")]
        extra = {
            "assist.q_norm": {"dtype": "float32", **scalar},
            "assist.g": {"dtype": "float32", **scalar},
            "assist.a_assist": vector(action_names()),
            "assist.dq_des": vector(leader_vel),
            "assist.tau_guide": vector([n for s in SIDES for n in _joints(s, "leader_", "effort")]),
        }
    environment = (
        {} if environment_names is None else {ENVIRONMENT: vector(list(environment_names))}
    )
    return {
        STATE: vector(state_names()),
        **environment,
        CONTACT: vector([n for s in SIDES for n in _joints(s, "", "tau_ext")]),
        LEADER_TORQUE: vector([n for s in SIDES for n in _joints(s, "leader_", "effort")]),
        **(
            {
                key: vector([n for s in SIDES for n in _joints(s, "", f"{q}_{stat}")])
                for key, (q, stat) in PRECURSORS.items()
            }
            if precursors
            else {}
        ),
        ACTION: vector(action_names()),
        REWARD: {"dtype": "float32", **scalar},
        DONE: {"dtype": "bool", **scalar},
        SUCCESS: {"dtype": "bool", **scalar},
        "timestamp": {"dtype": "float32", **scalar},
        **{k: {"dtype": "int64", **scalar} for k in INDEX_FEATURES[1:]},
        **extra,
        **({INTERVENTION: {"dtype": "bool", **scalar}} if intervention else {}),
        **(videos or {}),
    }


STATE_PARTS = (  # (group, key suffix) of each observation.state block, per side
    ("follower", "joint.pos"),
    ("follower", "joint.vel"),
    ("follower", "gripper.pos"),
    ("leader", "joint.pos"),
    ("leader", "joint.vel"),
    ("leader", "gripper.pos"),
)
ACTION_PARTS = ("joint.vel", "gripper.pos")


_STATE_KEYS = [(g == "leader", f"{s}_{k}") for s in SIDES for g, k in STATE_PARTS]
_ACTION_KEYS = [f"{s}_{k}" for s in SIDES for k in ACTION_PARTS]


# The features a live session can assemble into a learned model's observation (which of
# them a model reads, in which order, is its LearnConfig.observation_keys).
LIVE_OBSERVATION = (STATE, ENVIRONMENT, CONTACT, ELAPSED, CONTACT_LOAD, *PRECURSORS)
_CONTACT_KEYS = [f"{s}_joint.tau_ext" for s in SIDES]


def observation_size(keys: Sequence[str], environment: int) -> int:
    """Entries of the observation made of ``keys`` with ``environment`` object features."""
    contact = len(SIDES) * N_JOINTS
    sizes = {
        STATE: len(state_names()),
        ENVIRONMENT: environment,
        CONTACT: contact,
        ELAPSED: 1,
        CONTACT_LOAD: contact,
        **{key: contact for key in PRECURSORS},
    }
    unknown = [k for k in keys if k not in sizes]
    if unknown:
        raise KeyError(f"no live feature {unknown}; a session can give {list(LIVE_OBSERVATION)}")
    return sum(sizes[k] for k in keys)


def check_model_fits(
    name: str, keys: Sequence[str], obs_dim: int, act_dim: int, environment: int, where: str
) -> None:
    """Refuse, in one line, a model (``name``) whose observation features ``keys`` a live
    session ``where`` with ``environment`` object features cannot assemble, or whose
    sizes differ from what they give (another task, or an older observation layout)."""
    try:
        observed = observation_size(keys, environment)
    except KeyError as error:
        reason = error.args[0]
        raise CheckpointError(f"{name} reads a feature {where} cannot give: {reason}") from None
    wanted = (observed, len(action_names()))
    if (obs_dim, act_dim) != wanted:
        raise CheckpointError(
            f"{name} reads {obs_dim} observation and {act_dim} action values, but {where} "
            f"gives {wanted[0]} and {wanted[1]} for {list(keys)}: it was trained on another "
            "task or an older observation layout; train it again on data from there"
        )


def observation_vector(
    leader: dict[str, np.ndarray],
    follower: dict[str, np.ndarray],
    environment: np.ndarray,
    keys: Sequence[str],
    history: dict[str, np.ndarray] | None = None,
    precursors: dict[str, np.ndarray] | None = None,
) -> np.ndarray:
    """The observation of one instant as the learned model reads it: the features
    ``keys`` side by side, each laid out as in the dataset (entries are 1-D arrays, as
    the interfaces give them); ``history`` holds this frame's features with memory
    (:class:`teleguide.data.history.History`), for the keys that name them, and
    ``precursors`` the session frame's servo-rate precursors (``Frame.precursors``)."""
    parts: list[np.ndarray] = []
    for key in keys:
        if key == STATE:
            parts += [(leader if is_leader else follower)[k] for is_leader, k in _STATE_KEYS]
        elif key == ENVIRONMENT:
            parts.append(environment)
        elif key == CONTACT:
            parts.append(contact_vector(follower))
        elif key in (ELAPSED, CONTACT_LOAD):
            if history is None:
                raise KeyError(f"{key!r} needs the session's history features; none were given")
            parts.append(history[key])
        elif key in PRECURSORS:
            if not precursors:
                raise KeyError(f"{key!r} needs the session frame's precursors; none were given")
            parts += [precursors[k] for k in precursor_keys(key)]
        else:
            raise KeyError(f"no live feature {key!r}; a session can give {list(LIVE_OBSERVATION)}")
    return np.concatenate(parts)


def precursor_keys(feature: str) -> list[str]:
    """The session frame's ``precursors`` entries (per side) of one :data:`PRECURSORS`
    feature, in its order."""
    quantity, statistic = PRECURSORS[feature]
    return [f"{s}_joint.{quantity}_{statistic}" for s in SIDES]


def contact_vector(follower: dict[str, np.ndarray]) -> np.ndarray:
    """``observation.contact_torque`` of one frame: both followers' contact torques."""
    return np.concatenate([follower[k] for k in _CONTACT_KEYS])


def action_vector(command: dict[str, np.ndarray]) -> np.ndarray:
    """``action`` of one frame: per side the velocity command and the gripper command."""
    return np.concatenate([command[k] for k in _ACTION_KEYS])


def action_slices() -> dict[str, slice]:
    """Each arm's joint-velocity entries in ``action``."""
    width = N_JOINTS + 1
    return {s: slice(i * width, i * width + N_JOINTS) for i, s in enumerate(SIDES)}
