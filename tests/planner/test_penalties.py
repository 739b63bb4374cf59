"""Barrier and penalty terms E1, E2, E3."""

import pytest

from planner.penalties import Penalties


def test_terms_follow_planner_formulas():
    p = Penalties(late_arrival=True, t_p=10.0, K3=7.0)
    t = p.terms(peak=4.0, limit=5.0, omega=12.0, free_time=True)
    assert t["E1"] == pytest.approx(1.0 / (1.0e6 * 1.0))
    assert t["E2"] == pytest.approx(1.0 / (1.0e10 * 12.0))
    assert t["E3"] == pytest.approx(7.0 * 2.0)
    assert p.terms(4.0, 5.0, 9.0, True)["E3"] == 0.0


def test_positive_time_barrier_only_for_free_time():
    assert "E2" not in Penalties().terms(1.0, 5.0, 3.0, free_time=False)


def test_crossing_a_barrier_gives_an_increasing_finite_cost():
    p = Penalties()
    inside, _ = p.cost(100.0, 4.9, 5.0, 10.0, True)
    just, _ = p.cost(100.0, 5.0, 5.0, 10.0, True)
    far, _ = p.cost(100.0, 7.0, 5.0, 10.0, True)
    assert inside == pytest.approx(100.0 + 1e-5, rel=1e-9)
    assert 1e9 <= just < far < float("inf")
    late, _ = p.cost(100.0, 1.0, 5.0, -2.0, True)
    assert late > 1e9


def test_inadmissible_model_result_is_not_cheap():
    cost, _ = Penalties(barrier=False).cost(1.0, 1.0, 5.0, 1.0, False, admissible=False)
    assert cost >= 1e9
