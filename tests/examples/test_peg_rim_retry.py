"""examples/peg_rim_retry.py: a constructed rim landing, retried."""


def test_a_rim_landing_is_tried_again(load_example, capsys):
    load_example("peg_rim_retry").main(["--offsets", "0.0095,0,0", "--workers", "1"])
    (row,) = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| 9.5")]
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert int(cells[3]) >= 2  # attempts
    assert 0.0 < float(cells[4]) < 1.0  # the socket tilted, and did not fall over
