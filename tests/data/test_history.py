"""The observation's features with memory: known values on constructed signals, and the
same values from a recorded dataset as a live session computes."""

from __future__ import annotations

import numpy as np
import pytest

from teleguide.data.history import LOAD_TIME_CONSTANT_S, History, history_columns
from teleguide.data.reader import load_dataset
from teleguide.data.schema import CONTACT, CONTACT_LOAD, ELAPSED, STATE, observation_size
from teleguide.data.transitions import build_transitions
from teleguide.errors import DatasetError

FPS = 25.0


def _run(contact: np.ndarray, start: float = 3.0) -> dict[str, np.ndarray]:
    history = History()
    rows = [history.update(start + i / FPS, c) for i, c in enumerate(contact)]
    return {k: np.stack([r[k] for r in rows]) for k in (ELAPSED, CONTACT_LOAD)}


def test_elapsed_counts_seconds_from_the_first_frame():
    out = _run(np.zeros((50, 14)))
    np.testing.assert_allclose(out[ELAPSED][:, 0], np.arange(50) / FPS, atol=1e-12)


def test_a_chattering_press_reads_as_one_load_and_fades_after():
    """Contact that makes and breaks between samples (20 Nm, 0, 20 Nm, ...) settles near
    its mean and never reads zero while it lasts; once it ends it decays with the stated
    time constant."""
    press = np.zeros((100, 14))
    press[:50:2, 3] = -20.0  # the sign is the direction, the load its size
    load = _run(press)[CONTACT_LOAD][:, 3]
    assert load[1:50].min() > 5.0  # chatter never reads zero after the first frame
    assert abs(load[40:50].mean() - 10.0) < 1.5
    after = load[49 + round(LOAD_TIME_CONSTANT_S * FPS)] / load[49]
    assert abs(after - np.exp(-1.0)) < 0.05  # one time constant on: 1/e of it left
    assert np.all(load >= 0)


def test_nan_or_infinite_contact_reads_as_no_load():
    contact = np.full((5, 14), 4.0)
    contact[2, :] = np.nan
    contact[2, 3] = np.inf
    out = _run(contact)
    assert np.isfinite(out[CONTACT_LOAD]).all()
    assert out[CONTACT_LOAD][2, 0] < out[CONTACT_LOAD][1, 0]


def test_a_dataset_gives_the_history_features_its_frames_imply(collected):
    dataset = load_dataset(collected)
    base = build_transitions(dataset, 5, observation_keys=(STATE, CONTACT))
    keys = (STATE, CONTACT, ELAPSED, CONTACT_LOAD)
    full = build_transitions(dataset, 5, observation_keys=keys)
    width = base.observations.shape[1]
    assert full.observations.shape[1] == observation_size(keys, 0) == width + 1 + 14
    np.testing.assert_array_equal(full.observations[:, :width], base.observations)
    first = full.frame_index == 0
    assert not full.observations[first, width].any()  # every episode starts at 0 s
    frames = dataset.episode(0)
    expected = history_columns(frames, "episode 0")
    rows = full.episode_index == 0
    np.testing.assert_allclose(full.observations[rows, width], expected[ELAPSED][:, 0], 1e-6)


def test_history_without_contact_torques_is_refused_by_episode():
    with pytest.raises(DatasetError, match=r"episode 7: the history features need"):
        history_columns({"timestamp": np.zeros(3)}, "episode 7")
