"""Table I as the paper lays it out: its two groups, each under its title, in the
Markdown and LaTeX tables; ``--protocol paper`` runs the paper's tasks only."""

from __future__ import annotations

import numpy as np

from teleguide.eval.protocol import PAPER_TRIALS, EvalConfig, paper_protocol, share_at_bound
from teleguide.eval.report import grouped, latex_table, markdown_table
from teleguide.sim.tasks import GROUPS, PAPER_TASKS, TASKS, group_of, paper_tasks

TASK_ORDER = ["peg_insert", "cup_handover", "pen_uncap", "box_open"]


def results(tasks: list[str]) -> dict:
    entry = {"successes": 3, "trials": 4, "time_mean_s": 12.5, "time_std_s": 1.5}
    return {t: {"factr": entry, "ours": {**entry, "successes": 0}} for t in tasks}


def test_the_tasks_fall_into_the_papers_groups_in_its_order():
    for name in TASKS:
        group = group_of(name)
        assert (name in PAPER_TASKS) == (group is not None), name
        if group is not None:  # the paper's first four are Group 1, the other six Group 2
            assert group == (1 if PAPER_TASKS.index(name) < 4 else 2), name
    assert group_of("peg_insert") is None
    assert list(paper_tasks()) == [t for t in PAPER_TASKS if t in TASKS]
    assert grouped(TASK_ORDER) == [
        (GROUPS[1], ["pen_uncap", "box_open"]),
        (GROUPS[2], ["cup_handover"]),
        ("Not in the paper", ["peg_insert"]),
    ]


def test_markdown_has_one_table_per_group_under_its_title():
    text = markdown_table(results(TASK_ORDER), TASK_ORDER, ["factr", "ours"])
    blocks = text.split("\n\n")
    titles = [b for b in blocks if b.startswith("**")]
    assert [t.strip("*") for t in titles] == [GROUPS[1], GROUPS[2], "Not in the paper"]
    group_1 = blocks[blocks.index(titles[0]) + 1].splitlines()
    assert group_1[0] == (
        "| method | pen_uncap time (s) | pen_uncap success | box_open time (s) | box_open success |"
    )
    assert group_1[2] == "| factr | 12.5 ± 1.5 | 3/4 | 12.5 ± 1.5 | 3/4 |"
    assert group_1[3] == "| ours | - | 0/4 | - | 0/4 |"


def test_latex_spans_each_group_over_its_tasks():
    text = latex_table(results(TASK_ORDER), TASK_ORDER, ["factr"])
    lines = text.splitlines()
    assert r"\multicolumn{4}{c}{\textbf{Group 1}}" in lines[2]
    assert r"\multicolumn{2}{c}{\textbf{Group 2}}" in lines[2]
    assert lines[3].index("pen") < lines[3].index("box") < lines[3].index("cup")
    assert lines[3].index("cup") < lines[3].index("peg")
    assert lines[-2] == r"\end{tabular}" or lines[-1] == r"\end{tabular}"


def test_the_paper_protocol_runs_the_papers_tasks_and_its_forty_trials():
    config = paper_protocol(EvalConfig())
    assert config.tasks == paper_tasks() and "peg_insert" not in config.tasks
    assert config.trials == PAPER_TRIALS == 40
    assert paper_protocol(EvalConfig(trials=4)).trials == 4  # a quick look at all of them


def test_the_share_at_tau_max_counts_frames_with_any_joint_at_the_bound():
    torque = np.zeros((4, 14))
    torque[1, 3] = 0.8  # at the bound
    torque[2, 9] = -0.8 * (1 - 1e-9)  # a hair under it, either sign
    torque[3, 0] = 0.79  # below it
    assert share_at_bound(torque, 0.8) == 0.5
    assert share_at_bound(np.zeros((0, 14)), 0.8) == 0.0
