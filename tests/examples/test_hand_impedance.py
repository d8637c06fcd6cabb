"""examples/hand_impedance.py: the table and its two closing lines."""


def test_it_prints_every_joint_and_ends_with_the_two_deflections(load_example, capsys):
    load_example("hand_impedance").main()
    lines = capsys.readouterr().out.strip().splitlines()
    rows = [line for line in lines if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == 7
    wrist = float(lines[-2].removeprefix("wrist deflection rad: "))
    shoulder = float(lines[-1].removeprefix("shoulder deflection rad: "))
    assert 0.15 <= wrist <= 0.6
    assert 0 < shoulder < 0.05
    old = [float(row.split("|")[-2]) for row in rows]
    assert all(abs(x - 0.8 / 30) < 0.003 for x in old)  # the old hand: 30 Nm/rad everywhere
