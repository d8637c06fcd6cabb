"""The servo-rate precursors in a dataset: recorded by the collection, laid out as a
live session gives them to a model, and left out when an older collection resumes."""

from __future__ import annotations

import json

import numpy as np

from teleguide.data.columns import frame_columns, stack_frames
from teleguide.data.history import LiveObservation
from teleguide.data.reader import load_dataset
from teleguide.data.schema import CONTACT, PRECURSORS, STATE
from teleguide.sim.backend import make_sim_session
from teleguide.sim.collect import CollectConfig, collect


def test_a_collection_records_every_precursor_beside_the_frames_own_reading(collected):
    dataset = load_dataset(collected)
    for key, (quantity, statistic) in PRECURSORS.items():
        names = dataset.features[key]["names"]
        assert len(names) == 14 and names[0] == f"left_joint1.{quantity}_{statistic}"
    frames = dataset.episode(0)
    peak = frames["observation.contact_torque_peak"]
    rms = frames["observation.contact_torque_rms"]
    # The frame's own reading is the window's last: the peak is at least its magnitude.
    assert (peak >= np.abs(frames[CONTACT]) - 1e-6).all()
    assert (rms <= peak + 1e-6).all() and peak.max() > 0.0
    assert (frames["observation.tracking_error_peak"] > 0).any()


def test_the_live_observation_lays_them_out_as_the_dataset_does():
    _, session = make_sim_session("factr")
    frames = session.run(0.2)
    keys = (STATE, *PRECURSORS)
    observe = LiveObservation(keys)
    columns = frame_columns(stack_frames(frames), success=True)
    for k, frame in enumerate(frames):
        live = observe(frame.t, frame.leader, frame.follower, np.zeros(0), frame.precursors)
        recorded = np.concatenate([columns[key][k] for key in keys])
        np.testing.assert_allclose(live, recorded, rtol=1e-6, atol=1e-6)


def test_a_collection_begun_without_them_goes_on_without(tmp_path):
    out = tmp_path / "old"
    config = CollectConfig("peg_insert", operators="intermediate", episodes=1, seed=1, out=out)
    collect(config, progress=False)
    info_path = out / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    for key in PRECURSORS:  # as a dataset collected before they were recorded
        info["features"].pop(key)
    info_path.write_text(json.dumps(info))
    collect(CollectConfig(**{**config.__dict__, "episodes": 2}), progress=False)
    dataset = load_dataset(out)
    assert len(dataset.episodes) == 2
    assert not set(PRECURSORS) & set(dataset.features)
    assert not set(PRECURSORS) & set(dataset.episode(1))
