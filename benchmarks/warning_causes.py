"""The warning's lead, failure cause by failure cause.

A median lead over every failed episode hides which failures a warning can see coming:
an e-stop whose force rises within a frame, a cup that slides as it is set down, a
time-out. This script scores each model's episodes with its configured risk (refitted as
in training, threshold included): its held-out (or validation) episodes, or, for a model
trained with ``--folds``, every episode, each by the critic of the fold that held it out.
It prints, per cause, how many failures there were, the share warned at least 0.5 s ahead
(``--lead-s``) with its 95% interval (Wilson's, over episodes), and the median lead; and
the share of successes warned for longer than 0.5 s. ``--score`` reads one of the
references on the same folds instead (``time_alone``: the elapsed time; ``logistic``), to
tell a cause that no state precedes from one that the warning's inputs miss.

    python benchmarks/warning_causes.py runs/warn/models/peg_insert runs/warn/models/box_open
    python benchmarks/warning_causes.py runs/cv/base/pen_uncap --score time_alone
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from teleguide.learn.folds import SCORES
from teleguide.learn.metrics import lead_time, longest_warning
from teleguide.learn.score import fold_risks, held_out_risks, load_trained

LEAD_S = 0.5  # a warning this far ahead counts as warned in time
FALSE_ALARM_S = 0.5  # a success warned for longer than this was falsely alarmed
Z95 = 1.959964  # the normal quantile of a two-sided 95% interval


def wilson(hits: int, n: int) -> tuple[float, float]:
    """The 95% Wilson score interval of a share ``hits / n`` (exact at 0 and n, unlike
    the normal one); (nan, nan) for no episodes."""
    if n == 0:
        return math.nan, math.nan
    p, z2 = hits / n, Z95 * Z95
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def by_cause(model_dir: Path, score: str = "chosen") -> tuple[dict[str, list[float]], list[bool]]:
    """Each failure cause's leads (s) and each success's alarm, on the scored episodes
    (every episode, folds pooled, for a model trained with ``--folds``), by the
    configured risk or the reference ``score``."""
    trained = load_trained(model_dir)
    held = fold_risks(model_dir) or held_out_risks(model_dir)
    fps = trained.dataset.fps
    causes = {
        int(e["episode_index"]): str(e.get("cause") or "unknown") for e in trained.dataset.episodes
    }
    leads: dict[str, list[float]] = defaultdict(list)
    alarms: list[bool] = []
    for episode, risk, threshold, failure in zip(
        held.episodes,
        held.risks[score],
        held.thresholds[score],
        held.failure_frames,
        strict=True,
    ):
        if failure is None:
            alarms.append(longest_warning(risk, threshold) > FALSE_ALARM_S * fps)
        else:
            leads[causes[episode]].append(lead_time(risk, failure, threshold, fps))
    return dict(leads), alarms


def _share(hits: int, n: int) -> str:
    low, high = wilson(hits, n)
    return f"{hits} ({hits / n:.2f} [{low:.2f}, {high:.2f}])" if n else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders")
    parser.add_argument("--lead-s", type=float, default=LEAD_S, help="warned this far ahead (s)")
    parser.add_argument("--score", choices=SCORES, default="chosen", help="risk or reference")
    args = parser.parse_args()
    warned = f"warned >= {args.lead_s} s ahead (share [95%])"
    print(f"| model | cause | episodes | {warned} | median lead (s) |")
    print("|---|---|---|---|---|")
    for model_dir in args.models:
        name = f"{model_dir.parent.name}/{model_dir.name}"  # runs/x/<set>/<task>: both
        leads, alarms = by_cause(model_dir, args.score)
        for cause, values in sorted(leads.items()):
            ahead = sum(v >= args.lead_s for v in values)
            median = float(np.median(values))
            cells = f"{len(values)} | {_share(ahead, len(values))} | {median:.2f}"
            print(f"| {name} | {cause} | {cells} |")
        label = f"(successes; warned > {FALSE_ALARM_S} s)"
        alarmed = _share(sum(alarms), len(alarms))
        print(f"| {name} | {label} | {len(alarms)} | {alarmed} | - |")


if __name__ == "__main__":
    main()
