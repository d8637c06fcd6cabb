"""What a dataset holds, as text, and one episode's trajectories as a figure."""

from __future__ import annotations

from pathlib import Path

from teleguide.data.labels import outcome_counts
from teleguide.data.reader import Dataset
from teleguide.data.schema import CONTACT, STATE


def summarize_dataset(dataset: Dataset) -> dict:
    """Episodes, frames, outcomes by cause and by skill, and the features."""
    counts = outcome_counts(
        [
            (
                dataset.labels[e["episode_index"]].success,
                str(e.get("cause", "unknown")),
                str(e.get("skill", "unknown")),
            )
            for e in dataset.episodes
        ]
    )
    return {
        "root": str(dataset.root),
        "episodes": len(dataset.episodes),
        "frames": dataset.num_frames,
        "fps": dataset.fps,
        "hours": dataset.num_frames / dataset.fps / 3600,
        "tasks": sorted(dataset.tasks.values()),
        **counts,
        "features": {k: f["shape"] for k, f in dataset.features.items()},
    }


def format_summary(summary: dict) -> str:
    """The summary as a few aligned lines of text."""
    lines = [
        f"dataset   {summary['root']}",
        f"episodes  {summary['episodes']} ({summary['successes']} successes, "
        f"{summary['failures']} failures)",
        f"frames    {summary['frames']} at {summary['fps']} fps ({summary['hours'] * 60:.1f} min)",
        f"tasks     {'; '.join(summary['tasks'])}",
        "causes    " + (", ".join(f"{c} {n}" for c, n in summary["causes"].items()) or "none"),
        "by skill  "
        + ", ".join(
            f"{s} {v['successes']}/{v['successes'] + v['failures']}"
            for s, v in summary["by_skill"].items()
        ),
        "features",
    ]
    lines += [f"  {name:34s} {shape}" for name, shape in summary["features"].items()]
    return "\n".join(lines)


def plot_episode(dataset: Dataset, index: int, out: Path) -> Path:
    """Follower joint angles and contact torques of one episode, per arm, to a PNG;
    the failure frame is marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = dataset.episode(index)
    t = frames["timestamp"]
    names = dataset.features[STATE]["names"] or []
    contact_names = dataset.features[CONTACT]["names"] or []
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for col, side in enumerate(("left", "right")):
        joints = [
            i for i, n in enumerate(names) if n.startswith(f"{side}_joint") and n.endswith(".pos")
        ]
        torques = [i for i, n in enumerate(contact_names) if n.startswith(f"{side}_")]
        for i in joints:
            axes[0, col].plot(t, frames[STATE][:, i], lw=1, label=names[i].split("_")[1])
        for i in torques:
            axes[1, col].plot(t, frames[CONTACT][:, i], lw=1)
        axes[0, col].set_title(f"{side} follower")
        axes[0, col].set_ylabel("joint angle (rad)")
        axes[1, col].set_ylabel("contact torque (Nm)")
        axes[1, col].set_xlabel("time (s)")
    label = dataset.labels[index]
    if label.failure_frame is not None and len(t):
        for ax in axes.ravel():
            ax.axvline(t[min(label.failure_frame, len(t) - 1)], color="red", ls="--", lw=1)
    row = dataset.row(index)
    outcome = "success" if label.success else f"failure: {row.get('cause', 'unknown')}"
    fig.suptitle(f"episode {index} ({row.get('skill', '')}, {outcome})")
    axes[0, 0].legend(fontsize=7, ncol=4)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
