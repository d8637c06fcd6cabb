"""The rescue plot pairs each direction's agreement with its closed-loop point, per task,
and names what it could not find."""

import json

import pytest

from teleguide.errors import ConfigError


def _files(tmp_path):
    rows = []
    for task, direction, m in (
        ("peg_insert", "prior", -0.2),
        ("peg_insert", "vg", 0.6),
        ("cup_handover", "vg", 0.8),
    ):
        s = {"mean": m, "low": m - 0.1, "high": m + 0.1, "frames": 10}
        rows.append({"task": task, "direction": direction, "split": "fresh", "3d": s,
                     "across": {**s, "mean": m + 0.05}})  # fmt: skip
    agreement = tmp_path / "agreement.json"
    agreement.write_text(json.dumps(rows))
    sweep = tmp_path / "sweep.json"
    sweep.write_text(json.dumps({"rows": [
        {"task": "peg_insert", "method": "p1", "rescued": 2, "lost": 9},
        {"task": "peg_insert", "method": "p2", "rescued": 7, "lost": 6},
        {"task": "cup_handover", "method": "p2", "rescued": 14, "lost": 4},
        {"task": "pooled", "method": "p2", "rescued": 21, "lost": 10},
    ]}))  # fmt: skip
    return agreement, sweep


def test_each_direction_gets_its_agreement_and_its_rescues(load_example, tmp_path, capsys):
    example = load_example("rescues_vs_agreement")
    agreement, sweep = _files(tmp_path)
    out = tmp_path / "plot.png"
    pairs = (f"prior={sweep}#p1", f"vg={sweep}#p2")
    args = example.Args((agreement,), pairs, column="3d", out=out)
    found = example.points(args)
    assert {(p.direction, p.task, p.rescued - p.lost) for p in found} == {
        ("prior", "peg_insert", -7),
        ("vg", "peg_insert", 1),
        ("vg", "cup_handover", 10),
    }
    example.main(args)
    assert out.stat().st_size > 0
    assert "| vg | cup_handover | +0.80 [+0.70, +0.90] | 14 / 4 | +10 |" in capsys.readouterr().out


def test_a_missing_point_is_named_with_what_the_sweep_has(load_example, tmp_path):
    example = load_example("rescues_vs_agreement")
    agreement, sweep = _files(tmp_path)
    with pytest.raises(ConfigError, match="p1, p2"):
        example.points(example.Args((agreement,), (f"vg={sweep}#p3",)))
    with pytest.raises(ConfigError, match=r"label=sweep\.json#point"):
        example.points(example.Args((agreement,), ("vg",)))
    with pytest.raises(ConfigError, match="3d or across"):
        example.points(example.Args((agreement,), (f"vg={sweep}#p2",), column="2d"))
