"""Property tests of the guidance: bounds, rate limit, faults, transparency."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleguide.assist.guidance import (
    DIRECTIONS,
    LAWS,
    RISK_SOURCES,
    Guidance,
    GuidanceConfig,
    intensity,
    warning_intensity,
)
from teleguide.errors import ConfigError

SLICES = {"left": slice(0, 7), "right": slice(8, 15)}
GAINS = {"left": np.ones(7), "right": -np.ones(7)}


class _Calibration:
    def __init__(self, tau: float) -> None:
        self.tau = tau

    def normalise(self, q):
        return np.clip(np.asarray(q, dtype=float), 0.0, 1.0)


class StubWarning:
    """A warning that reads the failure probability alone (``aux``)."""

    failure = "head"

    def __init__(self, threshold: float = 0.2, smoothing_s: float = 0.2) -> None:
        self.threshold, self.smoothing_s = threshold, smoothing_s

    def raw(self, q_norm, p_fail, disagreement=None):
        return np.asarray(p_fail, dtype=float)


class StubModel:
    """A model whose score is a fixed Q~, whose failure probability is ``p_fail`` and
    whose action is given."""

    def __init__(
        self,
        q_norm: float,
        action: np.ndarray,
        tau: float = 0.5,
        p_fail: float = 0.0,
        warning: StubWarning | None = None,
    ) -> None:
        self.q_norm, self.action = q_norm, np.asarray(action, dtype=float)
        self.calibration = _Calibration(tau)
        self.p_fail, self.warning = p_fail, warning

    obs_dim, act_dim = 10, 16
    observation_keys = ("observation.state",)
    directions = DIRECTIONS  # the stub's action, whichever is asked

    def evaluate(self, s, a, failure=True, direction="actor"):
        q = np.full(len(s), self.q_norm)
        p = np.full(len(s), self.p_fail) if failure else None
        return q, p, np.tile(self.action, (len(s), 1))


finite = st.floats(-1e3, 1e3, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True)
configs = st.builds(
    GuidanceConfig,
    K_min=st.floats(0, 0.2),
    K_max=st.floats(0.2, 2.0),
    D_0=st.floats(0, 0.1),
    tau_max=st.floats(0.05, 2.0),
    tau_rate=st.floats(0.5, 50.0),
    kappa=st.floats(1, 40),
    dq_max=st.floats(0.001, 0.2),
    law=st.sampled_from(LAWS),
    risk=st.sampled_from(RISK_SOURCES),
)


def _run(guidance, steps, dq_values, t0=0.0, policy=False):
    """Servo ticks with per-tick leader velocities (and a policy tick every policy
    period when ``policy``); returns the torques (T, 2, 7)."""
    out = []
    per_policy = round(guidance.config.dt_pi / guidance.config.dt_s)
    for k in range(steps):
        if policy and k % per_policy == 0:
            guidance.policy_tick(t0 + k * guidance.config.dt_s, np.zeros(10), np.zeros(16))
        dq = dq_values[k % len(dq_values)]
        tau = guidance.servo_tick(t0 + k * guidance.config.dt_s, {"left": dq[0], "right": dq[1]})
        out.append(np.stack([tau["left"], tau["right"]]).copy())
    return np.array(out)


@settings(max_examples=60, deadline=None)
@given(
    config=configs,
    q_norm=st.floats(0, 1),
    action=st.lists(finite, min_size=16, max_size=16),
    dq=st.lists(st.lists(finite, min_size=14, max_size=14), min_size=1, max_size=5),
)
def test_torque_is_bounded_and_rate_limited(config, q_norm, action, dq):
    g = Guidance(
        StubModel(q_norm, action, p_fail=1 - q_norm, warning=StubWarning()), config, SLICES, GAINS
    )
    taus = _run(g, 60, [np.reshape(v, (2, 7)) for v in dq], policy=True)
    assert np.isfinite(taus).all()
    assert np.abs(taus).max() <= config.tau_max + 1e-9
    steps = np.abs(np.diff(np.concatenate([np.zeros((1, 2, 7)), taus]), axis=0))
    assert steps.max() <= config.tau_rate * config.dt_s + 1e-9


@settings(max_examples=60, deadline=None)
@given(
    obs=st.lists(anything, min_size=10, max_size=10),
    a_tele=st.lists(anything, min_size=16, max_size=16),
    action=st.lists(anything, min_size=16, max_size=16),
    q_norm=anything,
    dq=st.lists(anything, min_size=14, max_size=14),
)
def test_non_finite_anything_gives_finite_torque_that_decays_to_zero(
    obs, a_tele, action, q_norm, dq
):
    config = GuidanceConfig()
    g = Guidance(StubModel(0.0, np.full(16, 0.5)), config, SLICES, GAINS)
    g.policy_tick(0.0, np.zeros(10), np.zeros(16))
    _run(g, 20, [np.full((2, 7), 0.3)])  # guidance is on
    g.model = StubModel(q_norm, action)
    g.policy_tick(0.04, np.array(obs), np.array(a_tele))
    dq = np.reshape(dq, (2, 7))
    broken = not (
        np.isfinite(obs).all()
        and np.isfinite(a_tele).all()
        and np.isfinite(action).all()
        and math.isfinite(q_norm)
        and np.isfinite(dq).all()
    )
    taus = _run(g, 200, [dq], t0=0.04)
    assert np.isfinite(taus).all()
    assert np.abs(taus).max() <= config.tau_max
    if broken:
        assert np.abs(taus[-1]).max() == 0.0
        norms = np.abs(taus).max(axis=(1, 2))
        assert (np.diff(norms) <= 1e-12).all()  # decays, never jumps


def test_stale_policy_output_decays_to_zero():
    config = GuidanceConfig(law="attractor")  # it pulls a leader at rest
    g = Guidance(StubModel(0.0, np.full(16, 1.0)), config, SLICES, GAINS)
    g.policy_tick(0.0, np.zeros(10), np.zeros(16))
    taus = _run(g, 400, [np.zeros((2, 7))])  # 0.8 s with no new policy output
    assert np.abs(taus[20]).max() > 0.05  # guidance was on
    assert np.abs(taus[-1]).max() == 0.0  # and the watchdog took it away


def test_no_model_means_no_torque():
    g = Guidance(None, GuidanceConfig(), SLICES, GAINS)
    g.policy_tick(0.0, np.zeros(10), np.zeros(16))
    assert np.abs(_run(g, 50, [np.full((2, 7), 1.0)])).max() == 0.0


@settings(max_examples=40, deadline=None)
@given(
    margin=st.floats(0, 1),
    tau=st.floats(0.05, 0.95),
    dq=st.lists(st.floats(-3, 3), min_size=14, max_size=14),
    action=st.lists(st.floats(-3, 3), min_size=16, max_size=16),
    law=st.sampled_from(LAWS),
)
def test_transparent_when_safe_only_damping(margin, tau, dq, action, law):
    config = GuidanceConfig(K_min=0.0, law=law, risk="q")
    q_norm = min(tau + margin, 1.0)
    g = Guidance(StubModel(q_norm, action, tau=tau), config, SLICES, GAINS)
    dq = np.reshape(dq, (2, 7))
    taus = _run(g, 100, [dq], policy=True)
    assert g.output.g == 0.0 and g.output.valid
    damping = np.clip(-config.D_0 * dq, -config.tau_max, config.tau_max)
    np.testing.assert_allclose(taus[-1], damping, atol=1e-12)


def test_intensity_is_zero_above_tau_and_rises_below():
    assert intensity(0.8, 0.5, 15) == 0.0 and intensity(0.5, 0.5, 15) == 0.0
    assert 0.5 < intensity(0.4, 0.5, 15) < intensity(0.3, 0.5, 15) < 1.0
    assert intensity(-1e9, 0.5, 15) == 1.0


def test_an_infinite_score_is_a_fault_not_a_safe_score():
    g = Guidance(StubModel(np.inf, np.zeros(16)), GuidanceConfig(), SLICES, GAINS)
    out = g.policy_tick(0.0, np.zeros(10), np.zeros(16))
    assert not out.valid and g.faults == 1
    assert np.abs(_run(g, 50, [np.full((2, 7), 1.0)])).max() == 0.0


def _held(
    law: str, action: np.ndarray, a_tele: np.ndarray, dq: np.ndarray, **changes
) -> np.ndarray:
    """The steady torque (2, 7) of a law at full intensity (g = 1), with the
    operator's command ``a_tele`` and the leader moving at ``dq``, before saturation."""
    config = GuidanceConfig(
        law=law, tau_max=100.0, tau_rate=1e6, D_0=0.02, K_max=1.0, fixed_g=1.0, **changes
    )
    g = Guidance(StubModel(0.0, action), config, SLICES, GAINS)
    taus = []
    for k in range(400):
        if k % 20 == 0:
            g.policy_tick(k * config.dt_s, np.zeros(10), a_tele)
        tau = g.servo_tick(k * config.dt_s, {"left": dq[0], "right": dq[1]})
        taus.append(np.stack([tau["left"], tau["right"]]).copy())
    assert g.g_filtered > 1 - 1e-9
    return taus[-1]


def test_the_correction_law_pushes_only_where_the_actor_differs_from_the_operator():
    rng = np.random.default_rng(0)
    action = rng.uniform(-0.5, 0.5, 16)
    dq = rng.uniform(-1, 1, (2, 7))
    # The operator already commands what the actor would: only the damping is left,
    # whatever speed the leader moves at.
    np.testing.assert_allclose(_held("correction", action, action, dq), -0.02 * dq, atol=1e-9)
    # Otherwise the push is K_v S^-1 (a_assist - a_tele) (S = +1 left, -1 right).
    a_tele = action.copy()
    a_tele[2] -= 0.5  # left joint 3: the actor wants 0.5 rad/s more than the operator
    expected = -0.02 * dq
    expected[0, 2] += 1.0 * 0.5
    np.testing.assert_allclose(_held("correction", action, a_tele, dq), expected, atol=1e-9)
    # The attractor, at the same state, also pulls on the operator's own speed.
    attractor = _held("attractor", action, action, dq)
    assert np.abs(attractor - (-0.02 * dq)).max() > 0.1


def test_the_anisotropic_law_resists_only_motion_against_the_correction():
    action = np.zeros(16)
    a_tele = np.zeros(16)
    a_tele[0] = -0.5  # left: the correction points along +joint 1
    along, against, across = np.zeros((2, 7)), np.zeros((2, 7)), np.zeros((2, 7))
    along[0, 0], against[0, 0], across[0, 1] = 0.4, -0.4, 0.4
    for dq in (along, across):  # compliant along the correction and across it
        np.testing.assert_allclose(_held("anisotropic", action, a_tele, dq), -0.02 * dq, atol=1e-9)
    tau = _held("anisotropic", action, a_tele, against)
    np.testing.assert_allclose(tau[0, 0], -0.02 * -0.4 + 1.0 * 0.4, atol=1e-9)  # resisted
    assert np.abs(np.delete(tau.ravel(), 0)).max() < 1e-12
    # Standing still, nothing pushes the operator.
    assert np.abs(_held("anisotropic", action, a_tele, np.zeros((2, 7)))).max() < 1e-12


def test_the_anisotropic_law_resists_a_small_correction_in_proportion_to_its_size():
    action, a_tele = np.zeros(16), np.zeros(16)
    a_tele[0] = -0.5
    against = np.zeros((2, 7))
    against[0, 0] = -0.4
    full = _held("anisotropic", action, a_tele, against)[0, 0] - 0.02 * 0.4
    g = Guidance(StubModel(0.0, action), GuidanceConfig(), SLICES, GAINS)
    g.policy_tick(0.0, np.zeros(10), a_tele)
    size = float(np.linalg.norm(g._correction[0]))  # the leader correction, rad/s
    for share in (0.25, 0.5):  # full resistance at size / share: that share of it
        tau = _held("anisotropic", action, a_tele, against, anisotropic_full=size / share)
        assert tau[0, 0] - 0.02 * 0.4 == pytest.approx(share * full, rel=1e-9)
    at_full = _held("anisotropic", action, a_tele, against, anisotropic_full=size)
    assert at_full[0, 0] - 0.02 * 0.4 == pytest.approx(full, rel=1e-9)
    with pytest.raises(ConfigError, match="anisotropic_full"):
        GuidanceConfig(anisotropic_full=-1.0)


def test_an_unknown_law_is_refused_with_the_choices():
    with pytest.raises(ConfigError, match="attractor"):
        GuidanceConfig(law="spring")  # type: ignore[arg-type]


def _intensities(config: GuidanceConfig, model: StubModel, p_values: list[float]) -> list[float]:
    g = Guidance(model, config, SLICES, GAINS)
    out = []
    for k, p in enumerate(p_values):
        model.p_fail = p
        out.append(g.policy_tick(k * config.dt_pi, np.zeros(10), np.zeros(16)).g)
    return out


def test_the_warning_sets_no_intensity_under_its_alarm_and_a_rising_one_above():
    config = GuidanceConfig(risk="warning")
    model = StubModel(1.0, np.zeros(16), warning=StubWarning(threshold=0.2, smoothing_s=0.0))
    below, at, above, higher = _intensities(config, model, [0.1, 0.2, 0.4, 0.8])
    assert below == 0.0 and at == 0.0 and 0.0 < above < higher < 1.0
    assert above == warning_intensity(0.4, 0.2, config.kappa_warning)
    # Q~ = 1 says safe: with the paper's risk the same frames get no guidance.
    assert max(_intensities(GuidanceConfig(risk="q"), model, [0.1, 0.8])) == 0.0


def test_the_warning_is_low_passed_from_its_first_value():
    config = GuidanceConfig(risk="warning")
    model = StubModel(1.0, np.zeros(16), warning=StubWarning(threshold=0.2, smoothing_s=0.2))
    g = _intensities(config, model, [0.1] * 3 + [0.9] * 60)
    assert g[:3] == [0.0] * 3  # the first value starts the filter: no rise from zero
    rise = g[3:]
    assert 0.0 <= rise[0] < rise[3] < rise[-1] and np.all(np.diff(rise) >= 0)
    assert rise[-1] == pytest.approx(warning_intensity(0.9, 0.2, config.kappa_warning), abs=1e-3)


def test_max_takes_the_larger_intensity():
    warning = StubWarning(threshold=0.2, smoothing_s=0.0)
    for q_norm, p in ((0.1, 0.1), (1.0, 0.9), (0.3, 0.5)):
        model = StubModel(q_norm, np.zeros(16), warning=warning)
        (g_max,) = _intensities(GuidanceConfig(risk="max"), model, [p])
        expected = max(intensity(q_norm, 0.5, 15.0), warning_intensity(p, 0.2, 1.0))
        assert g_max == pytest.approx(expected)


def test_no_risk_means_full_intensity_whatever_the_score():
    safe = StubModel(1.0, np.zeros(16))  # Q~ = 1: the paper's risk gives g = 0 here
    assert _intensities(GuidanceConfig(risk="none"), safe, [0.0, 0.9]) == [1.0, 1.0]
    assert max(_intensities(GuidanceConfig(risk="q"), safe, [0.0, 0.9])) == 0.0
    with pytest.raises(ConfigError, match="none"):
        GuidanceConfig(risk="sometimes")  # type: ignore[arg-type]


def test_a_warning_risk_without_a_fitted_warning_is_refused():
    with pytest.raises(ConfigError, match=r"risk\.json"):
        Guidance(StubModel(0.5, np.zeros(16)), GuidanceConfig(risk="warning"), SLICES, GAINS)
    ensemble = StubWarning()
    ensemble.failure = "ensemble"
    with pytest.raises(ConfigError, match="ensemble"):
        Guidance(
            StubModel(0.5, np.zeros(16), warning=ensemble),
            GuidanceConfig(risk="max"),
            SLICES,
            GAINS,
        )


def test_the_chunk_direction_needs_a_model_that_has_it():
    actor_only = StubModel(0.5, np.zeros(16))
    actor_only.directions = ("actor",)  # a checkpoint trained without --chunk-frames
    with pytest.raises(ConfigError, match="chunk-frames"):
        Guidance(actor_only, GuidanceConfig(direction="chunk"), SLICES, GAINS)
    with pytest.raises(ConfigError, match="actor"):
        GuidanceConfig(direction="diffusion")  # type: ignore[arg-type]
