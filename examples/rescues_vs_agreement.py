"""Do directions that agree with the oracle rescue more trials in closed loop? (the plot)

Reads the agreement rows that ``benchmarks/direction_agreement.py --json`` writes (one file
per task) and the closed-loop points of ``teleguide sweep`` (``sweep.json``), and plots, per
task, each direction's net rescues against ``factr`` (rescued minus lost, on the same paired
trials) over its mean cosine with the oracle on one agreement split. Each ``--pairs`` entry
names a direction as the agreement rows label it, and the sweep point that ran it::

    "value_gradient (goal value)=runs/val/vg/sweep.json#anisotropic_q_K15_value_gradient"

Prints the table the plot shows, and writes the figure to ``--out``.

    python examples/rescues_vs_agreement.py --agreement runs/val/agreement_peg_insert.json \
        runs/val/agreement_cup_handover.json --pairs "actor=runs/val/d/sweep.json#..." \
        --out docs/results/rescues_vs_agreement.png
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import tyro

from teleguide.errors import ConfigError


@dataclass(frozen=True)
class Args:
    """Which agreement rows, which closed-loop points."""

    agreement: tuple[Path, ...]  # direction_agreement.py --json files, one per task
    pairs: tuple[str, ...]  # "agreement label=sweep.json#point"
    split: str = "fresh"  # the agreement split the x axis reads
    column: str = "across"  # "3d" or "across" (the horizontal parts alone)
    out: Path = Path("rescues_vs_agreement.png")


@dataclass(frozen=True)
class Point:
    """One direction on one task: its agreement and what it did in closed loop."""

    direction: str
    task: str
    cosine: float
    low: float
    high: float
    rescued: int
    lost: int


def _pair(spec: str) -> tuple[str, Path, str]:
    label, _, where = spec.partition("=")
    path, _, point = where.partition("#")
    if not (label and path and point):
        raise ConfigError(f"--pairs entry {spec!r}: expected 'label=sweep.json#point'")
    return label, Path(path), point


def points(args: Args) -> list[Point]:
    """Every (direction, task) that has both an agreement row and a closed-loop row."""
    if args.column not in ("3d", "across"):
        raise ConfigError(f"--column {args.column!r}: choose 3d or across")
    agreement = {}
    for path in args.agreement:
        for row in json.loads(path.read_text()):
            agreement[(row["direction"], row["task"], row["split"])] = row[args.column]
    out = []
    for spec in args.pairs:
        label, path, point = _pair(spec)
        rows = json.loads(path.read_text())["rows"]
        mine = [r for r in rows if r["method"] == point and r["task"] != "pooled"]
        if not mine:
            names = sorted({r["method"] for r in rows})
            raise ConfigError(f"{path}: no point {point!r}; it has {', '.join(names)}")
        for r in mine:
            s = agreement.get((label, r["task"], args.split))
            if s is None or s["mean"] is None:
                continue  # no agreement measured on this task
            cosine, low, high = s["mean"], s["low"], s["high"]
            out.append(Point(label, r["task"], cosine, low, high, r["rescued"], r["lost"]))
    return out


def main(args: Args) -> None:
    found = points(args)
    print(
        f"| direction | task | cosine with the oracle ({args.split}, {args.column}) "
        "| rescued / lost | net |"
    )
    print("|---|---|---|---|---|")
    for p in found:
        print(
            f"| {p.direction} | {p.task} | {p.cosine:+.2f} [{p.low:+.2f}, {p.high:+.2f}] | "
            f"{p.rescued} / {p.lost} | {p.rescued - p.lost:+d} |"
        )
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for task, marker in zip(sorted({p.task for p in found}), "os^v", strict=False):
        mine = [p for p in found if p.task == task]
        ax.errorbar(
            [p.cosine for p in mine],
            [p.rescued - p.lost for p in mine],
            xerr=[[p.cosine - p.low for p in mine], [p.high - p.cosine for p in mine]],
            fmt=marker,
            label=task,
            capsize=3,
        )
        for p in mine:
            ax.annotate(p.direction, (p.cosine, p.rescued - p.lost), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")  # fmt: skip
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.axvline(0.0, color="grey", lw=0.8)
    ax.set_xlabel(f"mean cosine with the oracle ({args.split}, {args.column}; 95% interval)")
    ax.set_ylabel("net rescues against factr (rescued - lost)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main(tyro.cli(Args))
