"""The teleoperation methods, one table: every row of the result table and every ablation.

Each :class:`MethodSpec` says what a method is made of (the leader-torque law under it,
whether it has a leader at all, the assistance on top and its intensity, which trained
model it reads), so that building a session, collecting, evaluating and reporting read
the same row instead of checking names. Add a method here and every command knows it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal, get_args

from teleguide.assist.guidance import (
    DIRECTIONS,
    LAWS,
    RISK_SOURCES,
    Direction,
    GuidanceConfig,
    Law,
    RiskSource,
)
from teleguide.errors import ConfigError, check_name

# Torque laws on a leader arm (built by :func:`teleguide.teleop.methods.make_leader_law`).
LeaderLaw = Literal["passive", "gello", "factr"]
LEADER_LAWS: tuple[LeaderLaw, ...] = get_args(LeaderLaw)
# How value-guided assistance acts: torque on the leaders, or mixing the commands.
Assist = Literal["guided", "blend"]


@dataclass(frozen=True)
class MethodSpec:
    """One teleoperation method."""

    name: str
    description: str
    # The torque law on the leaders; None: no leader arm (the intent drives the followers).
    leader: LeaderLaw | None
    vr: bool = False  # without a leader: tracked hand pose with VR's jitter and latency
    assist: Assist | None = None  # value-guided assistance on top of the leader law
    fixed_g: float | None = None  # constant intensity instead of the critic's (an ablation)
    # The guidance law this method always renders, the risk that always sets its
    # intensity and the direction it always takes (the paper's row keeps the paper's);
    # None: what the evaluation configures (GuidanceConfig.law, .risk, .direction).
    law: Law | None = None
    risk: RiskSource | None = None
    direction: Direction | None = None
    K_max: float | None = None  # Nm s/rad, GuidanceConfig.K_max, pinned likewise
    # The checkpoint an assisted method reads is MODELS/<task><model_variant>.
    model_variant: str = ""

    def __post_init__(self) -> None:
        if self.leader is not None and self.leader not in LEADER_LAWS:
            raise ConfigError(
                f"method {self.name}: leader law {self.leader!r} not in {LEADER_LAWS}"
            )
        if self.vr and self.leader is not None:
            raise ConfigError(f"method {self.name}: VR tracking replaces the leader arm")
        if self.assist is not None and self.leader is None:
            raise ConfigError(f"method {self.name}: assistance needs a leader arm")
        if self.fixed_g is not None and (self.assist is None or not 0 <= self.fixed_g <= 1):
            raise ConfigError(f"method {self.name}: fixed_g needs assistance and 0 <= g <= 1")
        pinned = (self.law, self.risk, self.direction, self.K_max)
        if any(x is not None for x in pinned) and self.assist is None:
            raise ConfigError(
                f"method {self.name}: a guidance law, risk, direction or K_max needs assistance"
            )
        if self.law is not None:
            check_name("guidance law", self.law, LAWS)
        if self.risk is not None:
            check_name("guidance risk", self.risk, RISK_SOURCES)
        if self.direction is not None:
            check_name("guidance direction", self.direction, DIRECTIONS)

    @property
    def has_leader(self) -> bool:
        """Whether an operator holds a leader arm (and so feels what it renders)."""
        return self.leader is not None

    @property
    def needs_model(self) -> bool:
        """Whether the method reads a trained critic and actor."""
        return self.assist is not None

    def guidance_for(self, configured: GuidanceConfig) -> GuidanceConfig:
        """The guidance this method runs when the evaluation configures ``configured``:
        what the method pins (its intensity, law, risk, direction, K_max) replaces what was
        configured."""
        return replace(
            configured,
            fixed_g=self.fixed_g if self.fixed_g is not None else configured.fixed_g,
            law=self.law if self.law is not None else configured.law,
            risk=self.risk if self.risk is not None else configured.risk,
            direction=self.direction if self.direction is not None else configured.direction,
            K_max=self.K_max if self.K_max is not None else configured.K_max,
        )


METHODS = {  # name -> MethodSpec
    spec.name: spec
    for spec in (
        MethodSpec(
            name="human",
            description="the operator's intent drives the followers (no leader)",
            leader=None,
        ),
        MethodSpec(
            name="gello",
            description="unilateral joint copy, gravity-compensated leader",
            leader="gello",
        ),
        MethodSpec(
            name="vr",
            description="tracked hand pose with jitter and latency, IK, no haptics",
            leader=None,
            vr=True,
        ),
        MethodSpec(
            name="factr",
            description="bilateral: contact torque reflected to the leader",
            leader="factr",
        ),
        MethodSpec(
            name="ours",
            description="factr plus value-guided impedance on the leaders, as configured",
            leader="factr",
            assist="guided",
        ),
        MethodSpec(
            name="ours_paper",
            description="the paper's Ours-LF: factr plus the attractor to the actor, set by Q~",
            leader="factr",
            assist="guided",
            law="attractor",
            risk="q",
            direction="actor",
            K_max=1.0,  # the gain the paper's row was built and measured with
        ),
        MethodSpec(
            name="ours_no_cql",
            description="ours with a critic trained at alpha = 0",
            leader="factr",
            assist="guided",
            model_variant="_no_cql",
        ),
        MethodSpec(
            name="ours_no_aux",
            description="ours with a critic trained at lambda_fail = 0",
            leader="factr",
            assist="guided",
            model_variant="_no_aux",
        ),
        MethodSpec(
            name="ours_chunk",
            description="ours with the behaviour prior's draws ranked by the chunk critic",
            leader="factr",
            assist="guided",
            direction="chunk",
        ),
        MethodSpec(
            name="ours_const_g",
            description="ours at a constant intensity g = 0.5",
            leader="factr",
            assist="guided",
            fixed_g=0.5,
        ),
        MethodSpec(
            name="ours_no_ff",
            description="ours without force feedback (gello under the guidance)",
            leader="gello",
            assist="guided",
        ),
        MethodSpec(
            name="blend",
            description="a = (1 - g) a_tele + g a_assist, no guidance torque",
            leader="factr",
            assist="blend",
        ),
    )
}
BASELINES = tuple(name for name, spec in METHODS.items() if not spec.needs_model)


def list_methods() -> dict[str, str]:
    """Method name -> one-line description."""
    return {name: spec.description for name, spec in METHODS.items()}


def get_method(name: str) -> MethodSpec:
    """The method called ``name``, or an error listing every method."""
    check_name("method", name, METHODS)
    return METHODS[name]
