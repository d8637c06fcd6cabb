"""teleguide inspect: the summary and the episode plot."""

from __future__ import annotations

import subprocess
import sys

import pytest

from teleguide.data.inspect import format_summary, summarize_dataset
from teleguide.data.reader import load_dataset
from teleguide.errors import DatasetError


def test_summary_counts_outcomes_by_cause_and_skill(collected):
    summary = summarize_dataset(load_dataset(collected))
    assert summary["episodes"] == 3 and summary["successes"] + summary["failures"] == 3
    assert sum(summary["causes"].values()) == summary["failures"] >= 1
    assert summary["by_skill"]["intermediate"]["failures"] == summary["failures"]
    assert summary["features"]["action"] == [16]
    text = format_summary(summary)
    assert "peg_knocked_over" in text and "observation.state" in text


def test_cli_prints_the_summary_and_writes_the_plot(collected, tmp_path):
    png = tmp_path / "ep.png"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "teleguide.cli",
            "inspect",
            str(collected),
            "--plot",
            "0",
            "--out",
            str(png),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "episodes  3" in result.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_cli_names_a_missing_dataset(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "teleguide.cli", "inspect", str(tmp_path / "nothing")],
        capture_output=True,
        text=True,
    )
    assert result.returncode != 0 and "info.json: file is missing" in result.stderr


@pytest.mark.parametrize("index", [99])
def test_plot_of_an_unknown_episode_names_the_episodes_there(collected, tmp_path, index):
    from teleguide.data.inspect import plot_episode

    with pytest.raises(DatasetError, match=rf"no episode {index}; it has \[0"):
        plot_episode(load_dataset(collected), index, tmp_path / "x.png")
