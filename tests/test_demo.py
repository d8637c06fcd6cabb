"""The platform demo end to end: force feedback lowers the contact torque of a press."""

from teleguide.cli import main
from teleguide.demo import press


def test_force_feedback_lowers_contact_torque_and_pushes_the_leader_back():
    gello, factr = press("gello"), press("factr")
    assert gello.peak_tau_ext > 30.0  # without feedback the servo presses at its limit
    assert factr.peak_tau_ext < 0.7 * gello.peak_tau_ext
    assert factr.pushed_back > 5 * gello.pushed_back
    assert factr.tracking_error < 0.005 and gello.tracking_error < 0.005


def test_cli_teleop_writes_json(tmp_path, monkeypatch, capsys):
    out = tmp_path / "press.json"
    monkeypatch.setattr("sys.argv", ["teleguide", "teleop", "--method", "gello", "--out", str(out)])
    main()
    assert '"method": "gello"' in out.read_text()


def test_cli_lists_tasks(monkeypatch, capsys):
    monkeypatch.setattr("sys.argv", ["teleguide", "tasks"])
    main()
    out = capsys.readouterr().out
    for name in ("cup_handover", "pen_uncap", "box_open", "peg_insert"):
        assert name in out


def test_cli_collect_writes_a_summary(tmp_path, monkeypatch):
    out = tmp_path / "run"
    argv = ["teleguide", "collect", "--task", "peg_insert", "--episodes", "1", "--out", str(out)]
    monkeypatch.setattr("sys.argv", argv)
    main()
    assert (out / "summary.json").exists()
    assert (out / "meta" / "info.json").exists()
    assert (out / "data" / "chunk-000" / "file-000.parquet").exists()
