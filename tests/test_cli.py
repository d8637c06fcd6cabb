"""The command line as a user meets it: every refusal is one line ``error: ...`` and exit
status 2, never a traceback; configs are taken whole."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import pytest

from teleguide.cli import main

CLI = [sys.executable, "-m", "teleguide.cli"]


def _refusal(args: list[str], cwd) -> str:
    """Run the CLI; assert it refused with exactly one ``error:`` line and status 2."""
    run = subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=cwd, timeout=120)
    lines = (run.stdout + run.stderr).strip().splitlines()
    assert run.returncode == 2, (run.returncode, lines)
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert "Traceback" not in run.stderr
    return lines[0]


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["collect", "--task", "laundry"], "unknown task 'laundry'; expected one of cup_handover"),
        (["evaluate", "--tasks", "peg_insert", "laundry"], "unknown task 'laundry'"),
        (["collect", "--task", "peg_insert", "--method", "telepathy"], "unknown method"),
        (["evaluate", "--methods", "factr", "telepathy"], "unknown method 'telepathy'"),
        (["teleop", "--method", "telepathy"], "unknown leader law 'telepathy'"),
        (["teleop", "--robot", "xarm"], "--robot xarm --leader dynamixel --station FILE"),
        (
            ["calibrate", "--side", "left", "--port", "/dev/ttyUSB-none", "--out", "l.json"],
            "/dev/ttyUSB-none: cannot read its USB latency timer",
        ),
        (
            ["teleop", "--robot", "xarm", "--leader", "dynamixel", "--station", "no.json"],
            "no.json: not a usable station file",
        ),
        (["collect", "--task", "peg_insert", "--operators", "wizard"], "unknown operators"),
        (["evaluate", "--skills", "wizard"], "unknown skill 'wizard'; expected one of expert"),
        (["train", "--dataset", "d", "--out", "o", "--steps", "0"], "LearnConfig.steps must be"),
        (["evaluate", "--methods", "ours"], "method ours needs --models"),
        (["evaluate", "--guidance.K-min", "20"], "GuidanceConfig needs 0 <= K_min <= K_max"),
        (["inspect", "no_such_dataset"], "no_such_dataset"),
        (["collect", "--task", "peg_insert", "--method", "ours"], "ours needs --model"),
        (
            ["collect", "--task", "peg_insert", "--method", "vr", "--explore-std", "0.1"],
            "no leader",
        ),
        (["collect", "--task", "peg_insert", "--seed=-1"], "seed >= 0"),
        (["evaluate", "--methods", "factr", "--seed=-3"], "seed >= 0"),
        (["evaluate", "--methods", "factr", "--cue-yield=-1"], "cue_yield must be finite"),
        (["train", "--dataset", "d", "--out", "o", "--save-every", "0"], "save_every must be"),
        (["train", "--dataset", "d", "--out", "o", "--tau-quantile", "2"], "tau_quantile must"),
    ],
)
def test_a_bad_setting_is_one_error_line(tmp_path, args, said):
    assert said in _refusal(args, tmp_path)


def test_collect_refuses_a_missing_checkpoint_before_making_its_folder(tmp_path):
    args = ["collect", "--task", "peg_insert", "--method", "ours", "--model", "nowhere"]
    assert "nowhere/model.safetensors: file is missing" in _refusal([*args, "--out", "d"], tmp_path)
    assert not (tmp_path / "d").exists()


def test_a_corrupt_checkpoint_under_evaluate_names_the_file(tmp_path):
    model = tmp_path / "models" / "pen_uncap"
    model.mkdir(parents=True)
    (model / "model.safetensors").write_bytes(b"\x00\x01 not safetensors")
    (model / "config.json").write_text(json.dumps({"q_bound": 20.0}))
    (model / "calibration.json").write_text(json.dumps({"q_min": 0, "q_max": 1, "tau": 0.5}))
    args = ["evaluate", "--tasks", "pen_uncap", "--methods", "ours", "--models", "models"]
    line = _refusal([*args, "--trials", "1", "--out", "ev"], tmp_path)
    assert "models/pen_uncap/model.safetensors: unreadable safetensors" in line
    assert not (tmp_path / "ev").exists()  # refused before anything ran


def test_evaluate_takes_the_guidance_config_whole(tmp_path, monkeypatch, capsys):
    """Baselines run with any guidance setting; the flags reach the config (a bad one is
    refused above), and lists are space-separated."""
    out = tmp_path / "ev"
    args = ["evaluate", "--tasks", "peg_insert", "--methods", "human", "--trials", "1"]
    main([*args, "--workers", "1", "--guidance.K-max", "3", "--out", str(out)])
    assert "| human |" in capsys.readouterr().out
    (record,) = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert record["method"] == "human" and record["operator_effort"] is None


def test_inspect_verify_reads_every_file_and_names_a_truncated_one(tmp_path, capsys):
    data = tmp_path / "data"
    main(["collect", "--task", "peg_insert", "--episodes", "1", "--out", str(data)])
    main(["inspect", str(data), "--verify"])
    assert "verified  1 data files" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["inspect", str(data), "--plot", "7"])
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: ") and "no episode 7; it has [0]" in line
    (parquet,) = (data / "data").rglob("*.parquet")
    parquet.write_bytes(parquet.read_bytes()[: parquet.stat().st_size // 2])
    with pytest.raises(SystemExit) as exit_:
        main(["inspect", str(data), "--verify"])
    assert exit_.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: ") and "file-000.parquet" in line


def test_teleop_on_the_station_never_falls_back_to_a_fake(tmp_path):
    """With no USB adapter behind the calibrated port, the station refuses in one line
    (before any arm is commanded) instead of running on anything else."""
    from teleguide.hw.dynamixel.calibration import save
    from teleguide.hw.testing.station import IPS, sample_calibration

    files = {}
    for side in ("left", "right"):
        files[side] = str(tmp_path / f"{side}.json")
        calibration = replace(sample_calibration(side), port=f"/dev/ttyUSB-none-{side}")
        save(calibration, tmp_path / f"{side}.json")
    station = {
        "leader": {"calibration": files, "current_limit": [0.5] * 7},
        "follower": {"ips": IPS},
    }
    (tmp_path / "station.json").write_text(json.dumps(station))
    args = ["teleop", "--robot", "xarm", "--leader", "dynamixel", "--station", "station.json"]
    assert "cannot read its USB latency timer" in _refusal(args, tmp_path)
