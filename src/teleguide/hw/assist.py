"""``ours`` on the real station: ``factr`` plus the value-guided impedance, fed each policy
tick with the observation the model was trained on.

A station knows its joints, grippers and contact torques, not the objects' poses, so a
model for it must be trained without ``observation.environment_state``
(``--observation-keys observation.state observation.contact_torque``, e.g. on a dataset
from ``teleguide collect-hw``). :func:`station_model` refuses any other before the arms
move. The guidance's own watchdog takes its torque to zero if policy ticks stop.

Without poses there is no goal value to follow, so the station's guidance is the choice
made before the goal value existed: the attractor toward the behaviour prior's mean at
``K_max`` 0.5, set by ``Q~`` (:data:`STATION_GUIDANCE`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from teleguide.assist.guidance import GuidanceConfig
from teleguide.assist.model import AssistModel
from teleguide.data.history import LiveObservation
from teleguide.data.schema import (
    CONTACT,
    ENVIRONMENT,
    STATE,
    action_vector,
    check_model_fits,
)
from teleguide.errors import ConfigError
from teleguide.learn.export import NumpyModel
from teleguide.teleop.methods import Guided
from teleguide.teleop.session import Frame

NO_POSES = np.zeros(0)  # the station's object features: none
# The choice made on validation operators before the goal value (57 of 80 against factr's
# 50, seeds 70000-70019, docs/results/assistance.md), with simulated models that read poses:
# a direction that needs none. A pose-free model has not been validated in closed loop.
STATION_GUIDANCE = GuidanceConfig(law="attractor", risk="q", direction="prior", K_max=0.5)


def station_model(path: Path | str) -> NumpyModel:
    """The checkpoint at ``path``, refused unless the station can give what it reads."""
    model = NumpyModel.load(path)
    check_station_model(model, str(path))
    return model


def check_station_model(model: AssistModel, name: str) -> None:
    """Refuse, in one line, a model that reads object poses (the station has none) or
    whose observation the station cannot assemble."""
    keys = tuple(model.observation_keys)
    if ENVIRONMENT in keys:
        raise ConfigError(
            f"model {name} reads {ENVIRONMENT} (object poses), which the station does not "
            f"have; train one with --observation-keys {STATE} {CONTACT}"
        )
    check_model_fits(
        f"model {name}", keys, model.obs_dim, model.act_dim, len(NO_POSES), "the station"
    )


class PolicyTick:
    """A session policy hook: the guidance's policy tick at every frame, on the frame's
    readings and, as ``a_tele``, the operator's mean command over the period the previous
    frame opened (completed when this frame was recorded)."""

    def __init__(self, guided: Guided, keys: tuple[str, ...]) -> None:
        self.guided, self.keys = guided, keys
        self._previous: Frame | None = None
        self._observe = LiveObservation(keys)
        self.ticks = 0

    def __call__(self, frame: Frame) -> bool:
        last = self._previous or frame
        obs = self._observe(frame.t, frame.leader, frame.follower, NO_POSES, frame.precursors)
        self.guided.policy_tick(frame.t, obs, action_vector(last.command))
        self._previous = frame
        self.ticks += 1
        return False  # never ends the session
