"""Does the warning tell a miss that ends the episode from one the operator tries again?

Some failures are the operator giving up: a cap pulled that stays on the pen, a spoon
lifted that stays on the table, judged missed, and no attempts left (a novice has two, the
others three; :class:`teleguide.sim.operator.OperatorParams`). The episode fails at that
judgement (``attempts exhausted``); the same miss on an earlier attempt is undone and
tried again, and the episode often goes on to succeed. A warning that reads one frame
cannot know how many attempts are left, so the question is what the frames before each
miss show, final or not.

For a model trained with ``--folds`` on a collection of ``factr`` episodes, every
episode that was retried or gave up is re-run from its recorded seed and operators
(checked: the re-run's cause and length must equal the recorded ones), with a hook that
notes each hand's miss judgements. Each miss is then read off the warning of the fold
that held its episode out (the configured risk, its threshold), as the by-cause tables
read failures: whether it is warned ``--lead-s`` ahead of the miss, the lead, and the
risk's peak over the second before it. Beside it, the time-matched comparison a
memoryless warning can at best make: the AUROC of that peak, final misses against
retried ones.

    python benchmarks/retry_misses.py runs/cv/base/pen_uncap runs/cv/base/soybean_scoop
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleguide.learn.metrics import auroc, lead_time
from teleguide.learn.score import fold_risks, load_trained
from teleguide.sim.monitor import GAVE_UP
from teleguide.sim.rollout import EpisodeRun, run_episode

LEAD_S = 0.5  # a miss warned this far ahead counts as warned in time
PEAK_S = 1.0  # the risk's peak is taken over this long before a miss


@dataclass(frozen=True)
class Miss:
    """One miss judgement: its episode, the hand, the time (s) and whether it ended the
    episode (no attempts left)."""

    episode: int
    side: str
    time: float
    final: bool


def _replay(
    job: tuple[str, str, int, int],
) -> tuple[int, str, int, list[tuple[str, float, bool]]]:
    """Re-run one ``factr`` episode (task, operators, seed, index); its index, cause,
    frames and each hand's miss judgements."""
    task, operators, seed, episode = job
    misses: list[tuple[str, float, bool]] = []
    arms = []

    def setup(run: EpisodeRun) -> None:
        arms.extend(run.hands.arms)
        retries = {arm.side: 0 for arm in arms}

        def hook(t, leader, follower) -> None:
            for arm in arms:
                if arm.retries > retries[arm.side]:
                    misses.append((arm.side, t, False))
                    retries[arm.side] = arm.retries

        run.session.servo_hooks.append(hook)

    result = run_episode(task, "factr", operators, seed, setup=setup)
    # The last judgement ends the episode, perhaps before another servo hook runs.
    misses += [(arm.side, arm.gave_up_at, True) for arm in arms if arm.gave_up_at is not None]
    frames = len(result.frames["timestamp"])
    return episode, result.outcome.cause or "success", frames, misses


def measure(model_dir: Path, workers: int) -> tuple[list[Miss], dict, str]:
    """Every miss of the model's retried or given-up episodes, the pooled held-out risks
    by episode, and the task."""
    trained = load_trained(model_dir)
    held = fold_risks(model_dir)
    if held is None:
        raise SystemExit(f"{model_dir}: not trained with --folds (no folds/ to pool)")
    episodes = {int(e["episode_index"]): e for e in trained.dataset.episodes}
    tasks = {str(e["task"]) for e in episodes.values()}
    methods = {str(e["method"]) for e in episodes.values()}
    if len(tasks) != 1 or methods != {"factr"}:
        raise SystemExit(f"{model_dir}: one task of factr episodes wanted, got {tasks} {methods}")
    task = tasks.pop()
    wanted = [
        i for i, e in episodes.items() if int(e["attempts"]) > 1 or str(e["detail"]) == GAVE_UP
    ]
    jobs = [(task, str(episodes[i]["operators"]), int(episodes[i]["seed"]), i) for i in wanted]
    with mp.get_context("spawn").Pool(workers) as pool:
        replays = pool.map(_replay, jobs)
    misses = []
    for episode, cause, frames, found in replays:
        recorded = episodes[episode]
        if cause != str(recorded["cause"] or "success") or frames != int(recorded["length"]):
            raise SystemExit(
                f"episode {episode} (seed {recorded['seed']}) re-ran as {cause} in {frames} "
                f"frames, recorded {recorded['cause']} in {recorded['length']}: not this code's"
            )
        misses += [Miss(episode, side, t, final) for side, t, final in found]
    risks = {
        e: (r, float(th))
        for e, r, th in zip(
            held.episodes, held.risks["chosen"], held.thresholds["chosen"], strict=True
        )
    }
    return misses, {"risks": risks, "fps": trained.dataset.fps, "episodes": episodes}, task


def summarise(misses: list[Miss], held: dict, lead_s: float = LEAD_S) -> dict:
    """Per kind of miss (final, retried): the leads (s) and the risk's peak over the
    second before each, over its fold's threshold (1 is the alarm); the retried misses
    in episodes that then succeeded; and, in the episodes that gave up, how often the
    final miss peaked above the same episode's first (the same person, the same step)."""
    fps = held["fps"]
    leads: dict[bool, list[float]] = {True: [], False: []}
    peaks: dict[bool, list[float]] = {True: [], False: []}
    first: dict[int, float] = {}
    last: dict[int, float] = {}
    succeeded = 0
    for miss in misses:
        risk, threshold = held["risks"][miss.episode]
        frame = min(round(miss.time * fps), len(risk) - 1)
        leads[miss.final].append(lead_time(risk, frame, threshold, fps))
        window = risk[max(0, frame - int(PEAK_S * fps)) : frame + 1]
        peak = float(np.max(window)) / threshold
        peaks[miss.final].append(peak)
        if miss.final:
            last[miss.episode] = peak
        else:
            first.setdefault(miss.episode, peak)
            succeeded += str(held["episodes"][miss.episode]["outcome"]) == "success"
    paired = [last[e] > first[e] for e in last if e in first]
    return {
        "leads": leads,
        "peaks": peaks,
        "warned": {k: sum(v >= lead_s for v in leads[k]) for k in leads},
        "auroc": auroc(peaks[True], peaks[False]),
        "succeeded": succeeded,
        "paired": (sum(paired), len(paired)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders (--folds)")
    parser.add_argument("--lead-s", type=float, default=LEAD_S)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    print(
        f"| task | misses: final (gave up) / retried | warned {args.lead_s} s ahead: final / "
        f"retried | risk's peak over the {PEAK_S:.0f} s before, over the alarm threshold, "
        "median: final / retried | AUROC of the peak, final vs retried | the same episode's "
        "final peak above its first | retried misses in episodes that then succeeded |"
    )
    print("|---|---|---|---|---|---|---|")
    for model_dir in args.models:
        misses, held, task = measure(model_dir, args.workers)
        m = summarise(misses, held, args.lead_s)
        final, retried = (len(m["leads"][k]) for k in (True, False))

        def median(values: list[float]) -> str:
            return f"{np.median(values):.2f}" if values else "-"

        print(
            f"| {task} | {final} / {retried} | {m['warned'][True]} / {m['warned'][False]} | "
            f"{median(m['peaks'][True])} / {median(m['peaks'][False])} | {m['auroc']:.2f} | "
            f"{m['paired'][0]} of {m['paired'][1]} | {m['succeeded']} of {retried} |"
        )


if __name__ == "__main__":
    main()
