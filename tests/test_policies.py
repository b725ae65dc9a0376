"""The decision policies: the Kalman filter changes nothing under the write-up's rule; the
early policy catches more of what an all-knowing controller could, keeps its attempts
honest, and knows nothing of the throw distribution (it works from either side of the
plane and in either direction along the rails)."""

from __future__ import annotations

import pytest

from lesson_lib.campaign import run_campaign
from lesson_lib.core.scenarios import ThrowDistribution
from lesson_lib.loop.config import POLICIES, LoopConfig, policy_name, with_policy

FROM_THE_OTHER_SIDE = ThrowDistribution(  # y mirrored: thrown from y < 0 towards +y
    p_low=(3.5, -4.0, 1.0), p_high=(5.0, -2.0, 2.0), v_low=(-5.0, 2.0, 3.0), v_high=(-3.0, 4.0, 6.0)
)
ALONG_PLUS_X = ThrowDistribution(  # x mirrored: thrown from x < 0 towards +x
    p_low=(-5.0, 2.0, 1.0), p_high=(-3.5, 4.0, 2.0), v_low=(3.0, -4.0, 3.0), v_high=(5.0, -2.0, 6.0)
)


@pytest.fixture(scope="module")
def early_200():
    return run_campaign(200, seed=0, config=with_policy(LoopConfig(), "early"), workers=2)


def test_policies_are_named_and_the_default_config_is_the_write_ups():
    assert policy_name(LoopConfig()) == "write-up"
    for name in POLICIES:
        assert policy_name(with_policy(LoopConfig(), name)) == name
    with pytest.raises(ValueError, match="unknown policy"):
        with_policy(LoopConfig(), "clairvoyant")


def test_the_kalman_filter_under_the_write_ups_rule_gives_the_same_campaign(campaign_200):
    """The filter equals the batch fit, so the same decisions, plans and misses follow."""
    kalman = run_campaign(200, seed=0, config=with_policy(LoopConfig(), "kalman-window"), workers=2)
    for a, b in zip(kalman.records, campaign_200.records, strict=True):
        assert (a.outcome, a.reason, a.n_solves) == (b.outcome, b.reason, b.n_solves), a.index
        if a.miss_m is not None:
            assert abs(a.miss_m - b.miss_m) < 1e-6, a.index


def test_deciding_early_catches_more_and_attempts_honestly(campaign_200, early_200):
    """On campaign seed 0 (200 throws): more of the all-knowing bound than the write-up's
    63 of 76, every intercepted throw within the bound, at least 98 % of the attempts
    intercepted, and misses as small."""
    s, w = early_200.summary, campaign_200.summary
    assert s.catchable_all_knowing == w.catchable_all_knowing == 76
    assert s.intercepted_of_catchable >= w.intercepted_of_catchable + 5, (s.intercepted_of_catchable, w)
    assert s.intercepted_of_catchable >= 0.93 * s.catchable_all_knowing
    assert s.intercepted_of_feasible >= 0.98 * s.predicted_feasible
    assert all(r.all_knowing_reason == "feasible" for r in early_200.records if r.outcome == "intercepted")
    assert s.miss_mm_intercepted.median <= 3.0 and s.miss_mm_intercepted.max <= 10.0


@pytest.mark.parametrize("distribution", [FROM_THE_OTHER_SIDE, ALONG_PLUS_X], ids=["other-side", "plus-x"])
def test_deciding_early_works_for_throws_it_was_not_tuned_on(distribution):
    """The rule uses only the observations: thrown from the other side of the plane, or
    along +x (where the start pose is farther from the crossings), it still catches most of
    what could be caught and keeps its attempts honest, and never fewer than the write-up."""
    early = run_campaign(
        100, seed=3, config=with_policy(LoopConfig(), "early"), workers=2, distribution=distribution
    ).summary
    window = run_campaign(100, seed=3, config=LoopConfig(), workers=2, distribution=distribution).summary
    assert early.catchable_all_knowing >= 15, early
    assert early.intercepted_of_catchable >= window.intercepted_of_catchable
    assert early.intercepted_of_catchable >= 0.85 * early.catchable_all_knowing, early
    assert early.intercepted_of_feasible >= 0.95 * early.predicted_feasible, early


def test_an_early_skip_for_a_physical_reason_is_never_made_on_a_few_observations(early_200, campaign_200):
    """A give-up below_ground / out_of_reach / not_in_time comes only after the write-up's
    0.15 s of watching (the write-up decides at its last step, 0.1458 s); commitments may
    come earlier, and do."""
    window_closes = max(r.decided_at for r in campaign_200.records if r.decided_at is not None)
    physical = [r for r in early_200.records if r.outcome == "skipped" and r.reason in ("below_ground", "out_of_reach")]
    assert physical and all(r.decided_at >= window_closes - 1e-12 for r in physical)
    assert min(r.decided_at for r in early_200.records if r.predicted_feasible) < window_closes - 0.05
