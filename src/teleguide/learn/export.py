"""The trained model for the real-time loop: plain NumPy weights and forward pass.

No torch import: the assistance path loads ``model.safetensors`` with safetensors'
NumPy reader and evaluates the same layers as :mod:`teleguide.learn.networks`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load_file

from teleguide.errors import CheckpointError, ConfigError
from teleguide.learn.calibration import Calibration
from teleguide.learn.config import PRIOR_STD_RANGE
from teleguide.learn.risk import RISK_FILE, Risk

GOAL_VALUE_FILE, GOAL_VALUE_META = "goal_value.safetensors", "goal_value.json"
NEAR_VALUE_FILE, NEAR_VALUE_META = "near_value.safetensors", "near_value.json"
DYNAMICS_FILE, DYNAMICS_META = "dynamics.safetensors", "dynamics.json"
TAKEOVER_FILE, TAKEOVER_META = "takeover.safetensors", "takeover.json"
_T = TypeVar("_T")

# What a checkpoint that does not record its observation read (before it was recorded).
OLDER_OBSERVATION = ("observation.state", "observation.environment_state")


def _read_json(path: Path) -> dict:
    """A checkpoint's JSON file, or a :class:`CheckpointError` naming it."""
    try:
        value = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(value, dict):
        raise CheckpointError(f"{path}: expected a JSON object")
    return value


def _layers(weights: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W, b) of an ``nn.Sequential`` of Linear/ReLU stored under ``prefix``."""
    indices = sorted(
        {
            int(k[len(prefix) :].split(".")[0])
            for k in weights
            if k.startswith(prefix) and k.endswith(".weight")
        }
    )
    return [(weights[f"{prefix}{i}.weight"], weights[f"{prefix}{i}.bias"]) for i in indices]


@dataclass(frozen=True)
class _Stack:
    """A policy network and both critic trunks as one forward pass: the three first
    layers as one matmul on ``[s, a]`` (the policy's rows for ``a`` are zero), then the
    hidden layers stacked ``(3, n, n)``, then the policy's output layer."""

    first: np.ndarray
    first_b: np.ndarray
    width: int
    hidden: list[tuple[np.ndarray, np.ndarray]]
    out: tuple[np.ndarray, np.ndarray]


def _stack(policy: list, t1: list, t2: list, act_dim: int) -> _Stack:
    policy_first = np.concatenate(
        [policy[0][0], np.zeros((len(policy[0][0]), act_dim), np.float32)], axis=1
    )
    return _Stack(
        first=np.ascontiguousarray(np.concatenate([policy_first, t1[0][0], t2[0][0]]).T),
        first_b=np.concatenate([policy[0][1], t1[0][1], t2[0][1]]),
        width=len(policy[0][1]),
        hidden=[
            (
                np.ascontiguousarray(np.stack([a[0].T, b[0].T, c[0].T])),
                np.stack([a[1], b[1], c[1]])[:, None, :],
            )
            for a, b, c in zip(policy[1:-1], t1[1:], t2[1:], strict=True)
        ],
        out=(np.ascontiguousarray(policy[-1][0].T), policy[-1][1]),
    )


class _ChunkCritic:
    """The chunk direction at run time (:class:`teleguide.learn.networks.ChunkDirection`):
    candidates from the prior's output, ranked by both success logits. The first layer's
    observation part is computed once per state, not once per candidate."""

    def __init__(self, w: dict[str, np.ndarray], obs_dim: int) -> None:
        self.noise = w["chunk.prior.noise"]  # (N, A)
        t1, t2 = _layers(w, "chunk.critic.trunk1."), _layers(w, "chunk.critic.trunk2.")
        first = np.concatenate([t1[0][0], t2[0][0]])  # (2 hidden, obs + act)
        self.first_s = np.ascontiguousarray(first[:, :obs_dim].T)
        self.first_u = np.ascontiguousarray(first[:, obs_dim:].T)
        self.first_b = np.concatenate([t1[0][1], t2[0][1]])
        self.width = len(t1[0][1])
        self.hidden = [
            (np.ascontiguousarray(np.stack([a[0].T, b[0].T])), np.stack([a[1], b[1]])[:, None])
            for a, b in zip(t1[1:], t2[1:], strict=True)
        ]
        heads = [w[f"chunk.critic.{h}.weight"][0] for h in ("head1", "head2")]
        self.heads = np.ascontiguousarray(np.stack(heads)[:, :, None])  # (2, hidden, 1)
        self.head_b = np.array([[w[f"chunk.critic.{h}.bias"][0]] for h in ("head1", "head2")])
        self.act_dim = self.noise.shape[1]
        low, high = np.log(PRIOR_STD_RANGE[0]), np.log(PRIOR_STD_RANGE[1])
        self.log_std_low, self.log_std_span = np.float32(low), np.float32(high - low)

    def logits(self, x_s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``min_j l_j`` ``(B, C)`` for standardised ``x_s`` ``(B, obs)`` and box-unit
        candidates ``u`` ``(B, C, A)``."""
        batch, count = u.shape[:2]
        h = (x_s @ self.first_s)[:, None, :] + u @ self.first_u  # (B, C, 2 hidden)
        h += self.first_b
        np.maximum(h, 0.0, out=h)
        h = h.reshape(batch * count, 2, self.width).transpose(1, 0, 2)  # (2, B C, hidden)
        for w, b in self.hidden:
            h = np.matmul(h, w)
            h += b
            np.maximum(h, 0.0, out=h)
        logit = np.matmul(h, self.heads)[..., 0]  # (2, B C)
        logit += self.head_b
        return logit.min(0).reshape(batch, count)

    def choose(self, x: np.ndarray, prior_out: np.ndarray) -> np.ndarray:
        """The best candidate in box units ``(B, A)``: the operator's command (the box-unit
        tail of ``x``), the prior's mean, then its draws."""
        a = self.act_dim
        x_s, u_tele = x[:, :-a], x[:, -a:]
        mean = np.tanh(prior_out[:, :a])
        std = np.exp(self.log_std_low + self.log_std_span / (1.0 + np.exp(-prior_out[:, a:])))
        draws = np.clip(mean[:, None, :] + std[:, None, :] * self.noise, -1.0, 1.0)
        candidates = np.concatenate([u_tele[:, None, :], mean[:, None, :], draws], 1)
        best = self.logits(x_s, candidates).argmax(1)
        return candidates[np.arange(len(candidates)), best]


def _load_beside(
    directory: Path, weights: str, meta: str, what: str, build: Callable[[dict, dict], _T]
) -> _T | None:
    """``build(weights, meta)`` from a file of weights and its JSON beside a checkpoint,
    or None where the checkpoint has none; a :class:`CheckpointError` naming the file when
    either is unreadable or not ``what`` it should be."""
    path = directory / weights
    if not path.is_file():
        return None
    try:
        return build(load_file(path), json.loads((directory / meta).read_text()))
    except (OSError, ValueError, KeyError, SafetensorError) as error:
        raise CheckpointError(f"{path}: not {what} ({error!r})") from None


def near_goal(x: np.ndarray, radius: float) -> np.ndarray:
    """Rows of goal-frame positions ``x`` (N, 3 R: x, y, z per relation) with some part
    within ``radius`` metres of its goal."""
    distances = np.linalg.norm(np.asarray(x).reshape(len(x), -1, 3), axis=2)
    return distances.min(axis=1) < radius


class GoalValue:
    """The goal value (:mod:`teleguide.learn.goal_value`): the success probability from
    the goal-frame positions of raw observations (NumPy, batch first). The near-term
    value, the probability of no failure within its horizon, is one too
    (:meth:`load` with ``near``)."""

    def __init__(
        self, weights: dict[str, np.ndarray], inputs: Sequence[int], radius: float = np.inf
    ) -> None:
        w = {k: np.asarray(v, dtype=np.float64) for k, v in weights.items()}
        self.inputs = np.asarray(inputs, dtype=np.intp)
        self.radius = float(radius)  # m: it was fitted where a part is this near its goal
        self._mean, self._std = w["mean"], w["std"]
        # Its members side by side, one success logit each.
        self._nets = _Ensemble(w, "net", len(self.inputs), "goal value")

    @classmethod
    def load(cls, directory: Path | str, near: bool = False) -> GoalValue | None:
        """The goal value saved in a checkpoint directory (``near``: the near-term one), or
        None where it has none."""
        files = (NEAR_VALUE_FILE, NEAR_VALUE_META) if near else (GOAL_VALUE_FILE, GOAL_VALUE_META)
        return _load_beside(
            Path(directory),
            *files,
            "a near-term goal value" if near else "a goal value",
            lambda w, meta: cls(w, meta["inputs"], float(meta.get("radius_m", np.inf))),
        )

    def covers(self, s: np.ndarray) -> np.ndarray:
        """Whether each raw observation lies where the value was fitted (a part within its
        radius of its goal); elsewhere its slope is an extrapolation."""
        return near_goal(np.asarray(s, dtype=np.float64)[:, self.inputs], self.radius)

    def success(self, s: np.ndarray) -> np.ndarray:
        """The success probability of each raw observation in ``s`` (B, obs_dim)."""
        return self.success_of_inputs(np.asarray(s, dtype=np.float64)[:, self.inputs])

    def success_of_inputs(self, inputs: np.ndarray) -> np.ndarray:
        """The success probability of each row of raw goal-frame positions (B, inputs):
        the observations' entries at :attr:`inputs`."""
        x = (np.asarray(inputs, dtype=np.float64) - self._mean) / self._std
        logit = self._nets.outputs(x)[..., 0]  # (members, B)
        # The members' mean, as np.mean computes it (a sum, then a division by the count)
        # without its Python wrapper.
        return np.add.reduce(_sigmoid(logit), axis=0) / self._nets.members


class _Ensemble:
    """Members of one MLP shape side by side, each ``x -> SiLU -> SiLU -> out``, named
    ``<prefix><k>.<layer>`` in the weights."""

    def __init__(self, w: dict[str, np.ndarray], prefix: str, width: int, what: str) -> None:
        names = {k.split(".")[0] for k in w}
        members = sorted(n for n in names if n.startswith(prefix) and n[len(prefix) :].isdigit())
        if not members or w[f"{members[0]}.0.weight"].shape[1] != width:
            raise CheckpointError(
                f"{what} reads {width} inputs; its {len(members)} networks' first layers "
                "take another number"
            )
        self.members = len(members)
        self._first = np.concatenate([w[f"{m}.0.weight"].T for m in members], axis=1)
        self._first_b = np.concatenate([w[f"{m}.0.bias"] for m in members])
        self._second = np.stack([w[f"{m}.2.weight"].T for m in members])
        self._second_b = np.stack([w[f"{m}.2.bias"][None] for m in members])
        self._out = np.stack([w[f"{m}.4.weight"].T for m in members])  # (members, hidden, n)
        self._out_b = np.stack([w[f"{m}.4.bias"][None] for m in members])

    def outputs(self, z: np.ndarray) -> np.ndarray:
        """Every member's output at inputs ``z`` (B, width): (members, B, out)."""
        z1 = z @ self._first + self._first_b
        h = (z1 * _sigmoid(z1)).reshape(len(z), self.members, -1).transpose(1, 0, 2)
        z2 = np.matmul(h, self._second) + self._second_b
        return np.matmul(z2 * _sigmoid(z2), self._out) + self._out_b

    def mean(self, z: np.ndarray) -> np.ndarray:
        """The members' mean output at inputs ``z`` (B, width)."""
        return self.outputs(z).mean(axis=0)


class GoalDynamics:
    """The look-ahead model (:mod:`teleguide.learn.dynamics`): where the goal value's
    inputs will be ``frames`` frames (``seconds``) on, from where they are ``x`` and where
    the commanded tool motion would carry them rigidly ``delta`` (NumPy, batch first)."""

    def __init__(
        self, weights: dict[str, np.ndarray], inputs: Sequence[int], frames: int, seconds: float
    ) -> None:
        w = {k: np.asarray(v, dtype=np.float64) for k, v in weights.items()}
        self.inputs = np.asarray(inputs, dtype=np.intp)
        self.frames, self.seconds = int(frames), float(seconds)
        self._nets = _Ensemble(w, "net", 2 * len(self.inputs), "look-ahead model")
        self._x_mean, self._x_std = w["x_mean"], w["x_std"]
        self._d_std, self._r_std = w["delta_std"], w["residual_std"]

    @classmethod
    def load(cls, directory: Path | str) -> GoalDynamics | None:
        """The look-ahead model saved in a checkpoint directory, or None where it has none."""
        return _load_beside(
            Path(directory),
            DYNAMICS_FILE,
            DYNAMICS_META,
            "a look-ahead model",
            lambda w, meta: cls(w, meta["inputs"], meta["frames"], meta["seconds"]),
        )

    def predict(self, x: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The members' mean predicted change of the inputs (B, inputs: the rigid motion
        ``delta`` plus what contact and slip change) and their spread (B,: the RMS over
        members of their distance from that mean, metres), for current inputs ``x`` and
        rigid motions ``delta`` (B, inputs)."""
        x = np.asarray(x, dtype=np.float64)
        delta = np.asarray(delta, dtype=np.float64)
        z = np.concatenate([(x - self._x_mean) / self._x_std, delta / self._d_std], axis=1)
        residual = self._nets.outputs(z) * self._r_std
        mean = residual.mean(axis=0)  # (B, inputs)
        spread = np.sqrt(np.square(residual - mean).sum(axis=2).mean(axis=0))
        return delta + mean, spread


class TakeoverMotion:
    """The takeover model (:mod:`teleguide.learn.intervention`): how fast the goal value's
    inputs would move (m/s) under the command of the expert who takes over, and under the
    operators' own, as functions of where they are (NumPy, batch first)."""

    def __init__(self, weights: dict[str, np.ndarray], inputs: Sequence[int]) -> None:
        w = {k: np.asarray(v, dtype=np.float64) for k, v in weights.items()}
        self.inputs = np.asarray(inputs, dtype=np.intp)
        n = len(self.inputs)
        self._expert = _Ensemble(w, "net", n, "takeover model")
        self._operators = _Ensemble(w, "operators", n, "takeover model's operators")
        self._x_mean, self._x_std, self._v_std = w["x_mean"], w["x_std"], w["velocity_std"]

    @classmethod
    def load(cls, directory: Path | str) -> TakeoverMotion | None:
        """The takeover model saved in a checkpoint directory, or None where it has none."""
        return _load_beside(
            Path(directory),
            TAKEOVER_FILE,
            TAKEOVER_META,
            "a takeover model",
            lambda w, meta: cls(w, meta["inputs"]),
        )

    def velocity(self, x: np.ndarray) -> np.ndarray:
        """The expert's mean velocity of the inputs (B, inputs; m/s) at raw inputs ``x``
        (B, inputs: the observations' entries at :attr:`inputs`)."""
        z = (np.asarray(x, dtype=np.float64) - self._x_mean) / self._x_std
        return self._expert.mean(z) * self._v_std

    def operators(self, x: np.ndarray) -> np.ndarray:
        """The operators' mean velocity of the inputs there (B, inputs; m/s)."""
        z = (np.asarray(x, dtype=np.float64) - self._x_mean) / self._x_std
        return self._operators.mean(z) * self._v_std


def _sigmoid(z: np.ndarray) -> np.ndarray:
    """The logistic function by tanh, which cannot overflow: ``0.5 + 0.5 tanh(z / 2)``,
    in one new array."""
    out = np.multiply(z, 0.5)
    np.tanh(out, out=out)
    out *= 0.5
    out += 0.5
    return out


class NumpyModel:
    """Actor and critic of a checkpoint, batch-first NumPy (float32 weights)."""

    def __init__(
        self,
        weights: dict[str, np.ndarray],
        q_bound: float,
        calibration: Calibration,
        observation_keys: tuple[str, ...] = OLDER_OBSERVATION,
        warning: Risk | None = None,
    ):
        w = {k: np.asarray(v, dtype=np.float32) for k, v in weights.items()}
        self.calibration = calibration
        self.warning = warning  # the failure warning fitted with it (risk.json)
        # The success value of the goal-frame positions (learn/goal_value.py), and the
        # look-ahead model of them (learn/dynamics.py), and the near-term value (no
        # failure within its horizon) of the same positions, where trained.
        self.goal_value: GoalValue | None = None
        self.near_value: GoalValue | None = None
        self.dynamics: GoalDynamics | None = None
        # What the expert who took over commanded (learn/intervention.py), where fitted.
        self.takeover: TakeoverMotion | None = None
        self.observation_keys = tuple(observation_keys)
        self.q_bound = float(q_bound)
        obs_mean, obs_std = w["norm.obs_mean"], w["norm.obs_std"]
        obs_low, obs_high = w["norm.obs_low"], w["norm.obs_high"]
        act_low, act_high = w["norm.act_low"], w["norm.act_high"]
        self.obs_dim, self.act_dim = len(obs_mean), len(act_low)
        # The policy (the actor, or the chunk direction's prior) and both critic trunks run
        # side by side (_stack), so that a batch-1 call is a few NumPy calls deep.
        t1, t2 = _layers(w, "critic.trunk1."), _layers(w, "critic.trunk2.")
        self._stacks = {"actor": _stack(_layers(w, "actor.net."), t1, t2, self.act_dim)}
        self._chunk: _ChunkCritic | None = None
        if "chunk.prior.noise" in w:  # trained with LearnConfig.chunk_frames > 0
            prior = _stack(_layers(w, "chunk.prior.net."), t1, t2, self.act_dim)
            # "chunk" ranks the prior's draws; "prior" takes its mean unranked (the
            # control that says what the ranking adds).
            self._stacks["chunk"] = self._stacks["prior"] = prior
            self._chunk = _ChunkCritic(w, self.obs_dim)
        self.directions = tuple(self._stacks)  # what evaluate's direction may be
        # Q1 on trunk 1, Q2 on trunk 2, the failure logit on trunk 1.
        q_heads = [w[f"critic.{h}.weight"][0] for h in ("head1", "head2")]
        self._q_heads = np.ascontiguousarray(np.stack(q_heads)[:, :, None])  # (2, hidden, 1)
        self._q_bias = np.array([[w[f"critic.{h}.bias"][0]] for h in ("head1", "head2")])
        self._fail = (w["critic.fail_head.weight"][0], w["critic.fail_head.bias"][0])
        self._act_mid = 0.5 * (act_high + act_low)
        self._act_half = 0.5 * (act_high - act_low)
        # [s, a] is clipped to the training box (in float64, so that huge inputs cannot
        # overflow), then standardised: s by the data's mean and std, a to [-1, 1].
        self._low64 = np.concatenate([obs_low, act_low]).astype(np.float64)
        self._high64 = np.concatenate([obs_high, act_high]).astype(np.float64)
        self._offset = np.concatenate([obs_mean, self._act_mid])
        self._scale = np.concatenate([1.0 / obs_std, 1.0 / self._act_half])

    @classmethod
    def load(cls, directory: Path | str) -> NumpyModel:
        """From a checkpoint directory written by :func:`teleguide.learn.checkpoint.save`."""
        directory = Path(directory)
        config = _read_json(directory / "config.json")
        calibration_path = directory / "calibration.json"
        data = _read_json(calibration_path)
        try:
            calibration = Calibration.from_dict(data)
        except CheckpointError as error:
            raise CheckpointError(f"{calibration_path}: {error}") from None
        weights_path = directory / "model.safetensors"
        try:
            weights = load_file(weights_path)
        except (SafetensorError, OSError) as error:
            raise CheckpointError(f"{weights_path}: unreadable safetensors ({error})") from None
        keys = config.get("dataset", {}).get("observation_keys", OLDER_OBSERVATION)
        warning = None
        risk_path = directory / RISK_FILE
        if risk_path.is_file():  # checkpoints from before the warning have none
            try:
                warning = Risk.from_dict(_read_json(risk_path))
            except CheckpointError as error:
                raise CheckpointError(f"{risk_path}: {error}") from None
        try:
            model = cls(weights, float(config["q_bound"]), calibration, tuple(keys), warning)
        except (KeyError, IndexError, ValueError, TypeError) as error:
            raise CheckpointError(
                f"{weights_path}: not the tensors of a teleguide model ({error!r})"
            ) from None
        model.goal_value = GoalValue.load(directory)
        model.near_value = GoalValue.load(directory, near=True)
        model.dynamics = GoalDynamics.load(directory)
        model.takeover = TakeoverMotion.load(directory)
        return model

    def _inputs(self, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``[s, a]`` clipped to the training range, ``s`` standardised and ``a`` in
        box units (float32, batch first)."""
        x = np.concatenate([np.asarray(s, dtype=np.float64), np.asarray(a, dtype=np.float64)], 1)
        np.maximum(x, self._low64, out=x)
        np.minimum(x, self._high64, out=x)
        x = x.astype(np.float32)
        x -= self._offset
        x *= self._scale
        return x

    def evaluate(
        self, s: np.ndarray, a: np.ndarray, failure: bool = True, direction: str = "actor"
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """``min(Q1, Q2)``, the failure probability (None unless ``failure``) and the
        direction's action (the actor's, the chunk critic's choice, or the behaviour
        prior's mean), for raw observations ``s`` and actions ``a`` (batch first)."""
        if direction not in self._stacks:
            raise ConfigError(
                f"direction {direction!r}: this model has {', '.join(self.directions)} "
                "(the chunk direction needs a model trained with --chunk-frames)"
            )
        stack = self._stacks[direction]
        x = self._inputs(s, a)
        h = x @ stack.first  # (B, 3 hidden): policy, trunk 1, trunk 2
        h += stack.first_b
        np.maximum(h, 0.0, out=h)
        h = h.reshape(len(h), 3, stack.width).transpose(1, 0, 2)  # (3, B, hidden)
        for w, b in stack.hidden:
            h = np.matmul(h, w)
            h += b
            np.maximum(h, 0.0, out=h)
        out = h[0] @ stack.out[0]
        out += stack.out[1]
        if self._chunk is not None and direction == "chunk":
            pi = self._chunk.choose(x, out)  # box units
        elif direction == "prior":
            pi = np.tanh(out[:, : self.act_dim])
        else:
            pi = np.tanh(out, out=out)
        pi *= self._act_half
        pi += self._act_mid
        q = np.matmul(h[1:], self._q_heads)[..., 0]  # (2, B): Q1 on trunk 1, Q2 on trunk 2
        q += self._q_bias
        q *= 1.0 / self.q_bound
        np.tanh(q, out=q)
        q = q.min(0) * self.q_bound
        p = None
        if failure:
            logit = h[1] @ self._fail[0] + self._fail[1]
            p = 1.0 / (1.0 + np.exp(-logit))
        return q, p, pi

    def score(self, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``min(Q1, Q2)`` and the failure probability for raw ``s`` and ``a``."""
        q, p, _ = self.evaluate(s, a)
        if p is None:  # evaluate computes it whenever failure=True, as here
            raise RuntimeError("evaluate(failure=True) returned no failure probability")
        return q, p

    def clip_action(self, a: np.ndarray) -> np.ndarray:
        """Raw actions clipped to the training box, as the model reads them."""
        return np.clip(
            np.asarray(a, dtype=np.float32),
            self._low64[self.obs_dim :],
            self._high64[self.obs_dim :],
        )

    def chunk_success(self, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The chunk critic's success logit ``min_j l_j(s, a)`` for raw ``s`` and chunk
        actions ``a`` (batch first): what the chunk direction ranks by."""
        if self._chunk is None:
            raise ConfigError("this model has no chunk critic (trained without --chunk-frames)")
        x = self._inputs(s, a)
        return self._chunk.logits(x[:, : self.obs_dim], x[:, None, self.obs_dim :])[:, 0]

    def act(self, s: np.ndarray) -> np.ndarray:
        """The actor's action for raw ``s``, inside the action box."""
        return self.evaluate(s, np.zeros((len(s), self.act_dim), np.float32), failure=False)[2]
