"""examples/operator_pace.py: a jittering, lagging image slows the careful pace."""


def test_vr_is_seen_as_less_certain_and_paced_slower_than_factr(load_example, capsys):
    load_example("operator_pace").main(["--methods", "vr", "factr"])
    rows = [line.split("|") for line in capsys.readouterr().out.splitlines()[3:]]
    (vr_seen, vr_pace), (ff_seen, ff_pace) = [(float(r[2]), float(r[3])) for r in rows]
    assert vr_seen > ff_seen and vr_pace < ff_pace
