"""The result report: results.json, the paper's Table I (Markdown, CSV, LaTeX), the
completion-time and success-rate figures, the paired comparison against ``factr``
(eval/paired.py), and report.md tying them together."""

from __future__ import annotations

import csv
import io
import json
from collections import Counter
from dataclasses import asdict
from pathlib import Path

import numpy as np

from teleguide.eval.paired import (
    HORIZON_S,
    REFERENCE,
    paired_rows,
    paired_summary,
    pooled_rows,
    statistics_table,
)
from teleguide.eval.protocol import EvalConfig, TrialRecord
from teleguide.sim.tasks import GROUPS, group_of
from teleguide.strict_json import dumps


def _mean(values: list[float | None]) -> float:
    """Mean of the finite values (NaN when none: written as null in results.json)."""
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def _number(value: float | None, digits: int) -> str:
    """A metric as text; a missing one (null in JSON, NaN in memory) reads ``nan``."""
    return f"{float('nan') if value is None else value:.{digits}f}"


def aggregate(trials: list[TrialRecord]) -> dict:
    """Per task and method: success, time over successes, e-stops, causes, assistance
    statistics and operator effort; plus every trial's record."""
    results: dict[str, dict[str, dict]] = {}
    groups = dict.fromkeys((r.task, r.method) for r in trials)
    for task, method in groups:
        rows = [r for r in trials if (r.task, r.method) == (task, method)]
        times = [r.time_s for r in rows if r.success]
        results.setdefault(task, {})[method] = {
            "trials": len(rows),
            "successes": len(times),
            "success_rate": len(times) / len(rows),
            "time_mean_s": float(np.mean(times)) if times else float("nan"),
            "time_std_s": float(np.std(times)) if times else float("nan"),
            "estops": sum(r.estop for r in rows),
            "causes": dict(Counter(r.cause for r in rows if not r.success).most_common()),
            "mean_g": _mean([r.mean_g for r in rows]),
            "mean_g_final": _mean([r.mean_g_final for r in rows]),
            "frac_g_above_0_5": _mean([r.frac_g_above_0_5 for r in rows]),
            "mean_abs_a_minus_a_tele": _mean([r.mean_abs_a_minus_a_tele for r in rows]),
            "operator_effort": _mean([r.operator_effort for r in rows]),
            "frac_tau_at_max": _mean([r.frac_tau_at_max for r in rows]),
            "attempts_mean": _mean([r.attempts for r in rows]),
        }
    return {"results": results, "trials": [asdict(r) for r in trials]}


def _cell_time(entry: dict) -> str:
    if not entry["successes"]:
        return "-"
    return f"{entry['time_mean_s']:.1f} ± {entry['time_std_s']:.1f}"


def table_rows(results: dict, tasks: list[str], methods: list[str]) -> list[list[str]]:
    """Table I: a row per method; per task the completion time (s, mean ± std over
    successes) and the success count."""
    rows = []
    for method in methods:
        row = [method]
        for task in tasks:
            entry = results[task][method]
            row += [_cell_time(entry), f"{entry['successes']}/{entry['trials']}"]
        rows.append(row)
    return rows


def grouped(tasks: list[str]) -> list[tuple[str, list[str]]]:
    """The tasks as Table I lays them out: the paper's Group 1, then Group 2, then the
    tasks the paper does not have, each in the order given; empty sections left out."""
    sections: dict[int | None, list[str]] = {1: [], 2: [], None: []}
    for task in tasks:
        sections[group_of(task)].append(task)
    return [
        ("Not in the paper" if g is None else GROUPS[g], members)
        for g, members in sections.items()
        if members
    ]


def markdown_table(results: dict, tasks: list[str], methods: list[str]) -> str:
    """Table I in Markdown: one table per group of the paper, each under its title."""
    parts = []
    for title, members in grouped(tasks):
        header = ["method", *[f"{t} {c}" for t in members for c in ("time (s)", "success")]]
        lines = [f"**{title}**", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in table_rows(results, members, methods)]
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


def csv_table(results: dict, tasks: list[str], methods: list[str]) -> str:
    """Table I as CSV (numbers, not formatted cells)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(
        [
            "method",
            *[
                f"{t}_{c}"
                for t in tasks
                for c in ("time_mean_s", "time_std_s", "successes", "trials")
            ],
        ]
    )
    for method in methods:
        row = [method]
        for task in tasks:
            e = results[task][method]
            row += [
                f"{e['time_mean_s']:.3f}",
                f"{e['time_std_s']:.3f}",
                e["successes"],
                e["trials"],
            ]
        writer.writerow(row)
    return buffer.getvalue()


def latex_table(results: dict, tasks: list[str], methods: list[str]) -> str:
    """Table I as a LaTeX tabular (booktabs), the paper's groups spanning their tasks."""
    sections = grouped(tasks)
    ordered = [t for _, members in sections for t in members]
    names = [t.replace("_", r"\_") for t in ordered]
    spans = " & ".join(
        rf"\multicolumn{{{2 * len(members)}}}{{c}}{{\textbf{{{title.split(':')[0]}}}}}"
        for title, members in sections
    )
    lines = [
        r"\begin{tabular}{l" + "cc" * len(ordered) + "}",
        r"\toprule",
        " & " + spans + r" \\",
        "Method & " + " & ".join(rf"\multicolumn{{2}}{{c}}{{{n}}}" for n in names) + r" \\",
        " & " + " & ".join(["Time (s) & Success"] * len(ordered)) + r" \\",
        r"\midrule",
    ]
    for row in table_rows(results, ordered, methods):
        cells = [c.replace("±", r"$\pm$") for c in row]
        cells[0] = cells[0].replace("_", r"\_")
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def figures(results: dict, tasks: list[str], methods: list[str], out: Path) -> None:
    """Grouped bars: completion time with error bars, and success rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(tasks))
    width = 0.8 / len(methods)
    for name, key, err, label in (
        ("completion_time.png", "time_mean_s", "time_std_s", "completion time (s)"),
        ("success_rate.png", "success_rate", None, "success rate"),
    ):
        fig, ax = plt.subplots(figsize=(max(6, 2.2 * len(tasks)), 3.8))
        for k, method in enumerate(methods):
            values = [results[t][method][key] for t in tasks]
            errors = [results[t][method][err] for t in tasks] if err else None
            ax.bar(
                x + (k - (len(methods) - 1) / 2) * width,
                np.nan_to_num(values),
                width,
                yerr=None if errors is None else np.nan_to_num(errors),
                capsize=3,
                label=method,
            )
        ax.set_xticks(x, tasks)
        ax.set_ylabel(label)
        if key == "success_rate":
            ax.set_ylim(0, 1)
        ax.legend(fontsize=8, ncol=min(len(methods), 5))
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)


PAIRED_TITLE = f"Paired against {REFERENCE}"
PAIRED_NOTE = (
    f"Trial i of a task pairs every method with {REFERENCE}: the same operator, seed and "
    f"initial state. Rescued / lost: the trials only the method / only {REFERENCE} "
    "completed; McNemar p: one-sided exact, that the method rescues more than it loses. "
    f"RMST: the restricted mean time to success up to {HORIZON_S:.0f} s, a failure "
    f"counting {HORIZON_S:.0f} s. SCT: success weighted by completion time against the "
    "fastest success on the same trial among the methods evaluated here, so it depends on "
    f"which ran. Paired time: the mean (method - {REFERENCE}) over the n trials both "
    "completed. Pooled rows take all tasks' pairs together."
)


def write_report(config: EvalConfig, trials: list[TrialRecord]) -> dict:
    """Write every report file into ``config.out``; returns results.json's content."""
    out = Path(config.out)
    tasks, methods = list(config.tasks), list(config.methods)
    data = aggregate(trials)
    results = data["results"]
    # Per task, then pooled per method. Without the reference, or without another method
    # to set against it, nothing pairs: no paired entry or section.
    records = [asdict(r) for r in trials]
    rows = paired_rows(records) + pooled_rows(records) if REFERENCE in methods else []
    paired = statistics_table(rows) if rows else None
    if paired is not None:  # ahead of the long list of trials
        data = {"results": results, "paired": paired_summary(records), "trials": data["trials"]}
    (out / "results.json").write_text(dumps(data, indent=2) + "\n")
    table = markdown_table(results, tasks, methods)
    paired_block = [] if paired is None else ["", f"**{PAIRED_TITLE}**", "", paired]
    (out / "table.md").write_text("\n".join([table, *paired_block]) + "\n")
    (out / "table.csv").write_text(csv_table(results, tasks, methods))
    (out / "table.tex").write_text(latex_table(results, tasks, methods))
    figures(results, tasks, methods, out)

    lines = [
        "# Evaluation report",
        "",
        f"{config.trials} trials per task and method; operators "
        f"{', '.join(config.skills)} (alternating), seeds {config.seed}-"
        f"{config.seed + config.trials - 1}, the same operator and initial state for every "
        "method in a trial.",
        "",
        "## Table I: completion time (mean ± std over successes) and success",
        "",
        table,
        "",
        "![completion time](completion_time.png) ![success rate](success_rate.png)",
        "",
    ]
    if paired is not None:
        lines += [f"## {PAIRED_TITLE}", "", PAIRED_NOTE, "", paired, ""]
    lines += [
        "## Beyond the paper",
        "",
        "| task | method | e-stops | attempts | mean g | g over the last second | time g > 0.5 | "
        "mean abs(a - a_tele) (rad/s) | operator effort (Nm² s) | torque at tau_max | "
        "failure causes |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for task in tasks:
        for method in methods:
            e = results[task][method]
            lines.append(
                f"| {task} | {method} | {e['estops']} | {e['attempts_mean']:.2f} | "
                f"{e['mean_g']:.2f} | {e['mean_g_final']:.2f} | "
                f"{e['frac_g_above_0_5']:.0%} | {e['mean_abs_a_minus_a_tele']:.3f} | "
                f"{e['operator_effort']:.1f} | {e['frac_tau_at_max']:.1%} | {e['causes']} |"
            )
    if config.models is not None:
        lines += [
            "",
            "## Critic on held-out episodes (from each model's metrics.json)",
            "",
            "| model | AUROC 1-Q~ | AUROC aux | risk | time-matched AUROC | lead time median (s) "
            "| false alarms |",
            "|---|---|---|---|---|---|---|",
        ]
        for path in sorted(Path(config.models).glob("*/metrics.json")):
            m = json.loads(path.read_text())
            cells = [
                _number(m[k], digits)
                for k, digits in (
                    ("auroc_q", 3),
                    ("auroc_aux", 3),
                    ("time_matched_auroc", 3),
                    ("lead_time_median_s", 2),
                    ("false_alarm_rate", 2),
                )
            ]
            cells.insert(2, str(m.get("risk", "q")))
            lines.append(f"| {path.parent.name} | {' | '.join(cells)} |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return data
