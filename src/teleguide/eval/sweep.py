"""A grid of assistance settings, each paired against one ``factr`` run, on validation seeds.

Every point of the grid (a guidance law, a risk that sets the intensity, a ``K_max``, a
direction) runs
the assisted method ``ours`` with that setting through :func:`teleguide.eval.protocol.evaluate`
into a folder of its own, ``OUT/points/<point>/``; the reference method runs once into
``OUT/reference/`` (its trials do not depend on the guidance). Trial ``i`` has the same
operator and initial state in every folder, so each point is paired with the reference
trial by trial (:mod:`teleguide.eval.paired`). Each folder's ``trials.jsonl`` resumes as
``evaluate`` resumes: a sweep stopped halfway runs only what it has left.

``OUT/sweep.md`` and ``OUT/sweep.json`` hold the table: per task and pooled over tasks,
each point's successes against the reference's, rescued and lost trials with the one-sided
McNemar p-value, the restricted mean time to success, success weighted by completion time
and the paired time. Settings are chosen on validation seeds (the default, well away from
the held-out evaluation's); a held-out range is named before it is run, and run once.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from teleguide.assist.guidance import DIRECTIONS, LAWS, RISK_SOURCES, Direction, Law, RiskSource
from teleguide.errors import ConfigError, check_name
from teleguide.eval.paired import REFERENCE, paired_rows, pooled_rows, statistics_table
from teleguide.eval.protocol import EvalConfig, evaluate
from teleguide.strict_json import dumps

VALIDATION_SEED = 70_000  # trial i's operator is seed + i: apart from the held-out 100000+
ASSISTED = "ours"  # the method every point runs: the one whose setting is being chosen


def _validation_eval() -> EvalConfig:
    return EvalConfig(
        tasks=("peg_insert", "cup_handover"),
        methods=(ASSISTED,),
        trials=20,
        seed=VALIDATION_SEED,
        models=Path("runs/models"),  # as teleguide evaluate's examples
    )


@dataclass(frozen=True)
class SweepConfig:
    """The grid, and the evaluation each point runs (its methods are set by the sweep)."""

    eval: EvalConfig = field(default_factory=_validation_eval)
    laws: tuple[Law, ...] = LAWS  # GuidanceConfig.law of each point
    risks: tuple[RiskSource, ...] = ("q",)  # GuidanceConfig.risk of each point
    K_max: tuple[float, ...] = (1.0,)  # Nm s/rad, GuidanceConfig.K_max of each point
    directions: tuple[Direction, ...] = ("actor",)  # GuidanceConfig.direction of each point
    out: Path = Path("runs/sweep")

    def __post_init__(self) -> None:
        if not (self.laws and self.risks and self.K_max and self.directions):
            raise ConfigError(
                "a sweep needs at least one law, one risk, one K_max and one direction"
            )
        for law in self.laws:
            check_name("guidance law", law, LAWS)
        for risk in self.risks:
            check_name("guidance risk", risk, RISK_SOURCES)
        for direction in self.directions:
            check_name("guidance direction", direction, DIRECTIONS)
        if not all(math.isfinite(k) and k >= self.eval.guidance.K_min for k in self.K_max):
            raise ConfigError(f"every K_max must be finite and >= K_min; got {self.K_max}")

    def points(self) -> dict[str, EvalConfig]:
        """Each point's name and its evaluation, in grid order."""
        grid = itertools.product(self.laws, self.risks, self.K_max, self.directions)
        out = {}
        for law, risk, k_max, direction in grid:
            # The actor's points keep the names they had before directions were swept.
            name = f"{law}_{risk}_K{k_max:g}" + ("" if direction == "actor" else f"_{direction}")
            guidance = replace(
                self.eval.guidance, law=law, risk=risk, K_max=k_max, direction=direction
            )
            out[name] = replace(
                self.eval,
                methods=(ASSISTED,),
                guidance=guidance,
                out=self.out / "points" / name,
                record=None,
            )
        return out

    def reference(self) -> EvalConfig:
        """The reference method's evaluation: the same trials, no assistance."""
        return replace(self.eval, methods=(REFERENCE,), out=self.out / "reference", record=None)


def sweep(config: SweepConfig, progress: bool = True) -> str:
    """Run (or finish) the reference and every point; write and return the table."""
    reference = [asdict(r) for r in evaluate(config.reference(), progress)]
    trials = list(reference)
    for name, point in config.points().items():
        # Renamed to the point: the paired statistics set each "method" against factr.
        trials += [{**asdict(r), "method": name} for r in evaluate(point, progress)]
    rows = paired_rows(trials) + pooled_rows(trials)
    table = statistics_table(rows)
    base = config.eval
    lines = [
        "# Guidance sweep",
        "",
        f"`{ASSISTED}` at each point against `{REFERENCE}`: tasks {', '.join(base.tasks)}; "
        f"{base.trials} trials each, operators {', '.join(base.skills)} (alternating), seeds "
        f"{base.seed}-{base.seed + base.trials - 1}; models {base.models}; the rest of the "
        f"guidance as configured ({_changed(config)}).",
        "",
        table,
    ]
    text = "\n".join(lines) + "\n"
    config.out.mkdir(parents=True, exist_ok=True)
    (config.out / "sweep.md").write_text(text)
    summary = {"points": list(config.points()), "rows": [asdict(r) for r in rows]}
    (config.out / "sweep.json").write_text(dumps(summary, indent=2) + "\n")
    return text


def _changed(config: SweepConfig) -> str:
    """The guidance fields that differ from the defaults, other than the swept ones."""
    default = type(config.eval.guidance)()
    swept = {"law", "risk", "K_max", "direction"}
    changed = [
        f"{k} {v}"
        for k, v in asdict(config.eval.guidance).items()
        if k not in swept and v != getattr(default, k)
    ]
    return ", ".join(changed) or "defaults"
