"""MDP grids: offsets, lattices (shift, tighten), the pass schedule, the
backward pass, and the phase-space tessellation with its clipping rules."""

import numpy as np
import pytest

from planner.grid import Lattice, PassSchedule, offsets, region, stage_offsets, tessellate
from planner.mdp import backward_pass, pass_trajectories
from planner.phase_stages import build_curve


def test_offsets_put_the_zeroth_point_first():
    assert offsets(1) == [0]
    assert offsets(3) == [0, -1, 1]
    assert stage_offsets([3, 3])[0] == (0, 0) and len(stage_offsets([3, 3, 3])) == 27
    with pytest.raises(ValueError):
        offsets(4)


def test_lattice_points_survive_a_shift_and_a_halving_bit_for_bit():
    lat = Lattice.around([0.7853, -0.524], 0.2)
    before = {k: lat.value([k, -k]).tobytes() for k in range(-4, 5)}
    lat.shift([2, -2])
    assert lat.current.tobytes() == before[2]
    lat.tighten(2)
    # the old points are the even offsets of the halved lattice
    for k in range(-1, 3):
        assert lat.value([2 * k, -2 * k]).tobytes() == before[2 + k]
    assert lat.step.tolist() == [0.1, 0.1]


def test_pass_schedule_shifts_tightens_and_stops():
    s = PassSchedule(rel_tol=0.01)
    assert s.decide(100.0, 100.0, moved=False) == "tighten"   # too coarse, nothing found yet
    assert s.decide(100.0, 80.0, moved=True) == "shift"
    assert s.decide(80.0, 79.5, moved=True) == "tighten"      # a pass gaining < 1 % ends the level
    assert s.decide(79.5, 79.4, moved=True) == "stop"         # a level gaining < 1 %
    patient = PassSchedule(rel_tol=0.01, patience=2)
    patient.decide(100.0, 90.0, moved=False)
    assert patient.decide(90.0, 90.0, moved=False) == "tighten"
    assert patient.decide(90.0, 90.0, moved=False) == "stop"


@pytest.mark.parametrize("Q,P,N,M", [(3, 3, 5, 9), (5, 3, 3, 1), (3, 3, 5, 1), (3, 1, 7, 1)])
def test_trajectories_per_pass_follow_planner_md(Q, P, N, M):
    S = Q**P
    assert pass_trajectories([1] + [S] * (N - 2) + [M]) == S * ((N - 3) * (S - 1) + M)


class CountingBowl:
    """Cost of a choice: squared distance of the point indices from a target;
    counts the distinct choices it is asked for (a cache)."""

    def __init__(self, target):
        self.target, self.seen, self.calls = tuple(target), set(), 0

    def map(self, choices):
        from types import SimpleNamespace

        out = []
        for c in choices:
            self.calls += 1
            self.seen.add(c)
            out.append(SimpleNamespace(cost=float(sum((a - b) ** 2
                                                      for a, b in zip(c, self.target)))))
        return out


def test_backward_pass_finds_a_separable_optimum_with_the_planned_cost():
    counts = [1, 4, 4, 4, 3]
    bowl = CountingBowl((0, 3, 1, 2, 1))
    out = backward_pass(counts, lambda c: c, bowl)
    assert out.choice == (0, 3, 1, 2, 1) and out.cost == 0.0
    # distinct trajectories = planner.md's count (the zeroth point's are shared)
    assert len(bowl.seen) == out.trajectories == pass_trajectories(counts)


def test_backward_pass_prefers_the_zeroth_point_on_ties():
    out = backward_pass([1, 3, 3, 1], lambda c: c, CountingBowl((0, 0, 0, 0)))
    flat = type("Flat", (), {"map": lambda self, cs: [type("E", (), {"cost": 1.0})()
                                                      for _ in cs]})()
    assert out.choice == (0, 0, 0, 0)
    assert backward_pass([1, 3, 3, 1], lambda c: c, flat).choice == (0, 0, 0, 0)


# ---------------------------------------------------------------- phase space


def test_one_dimensional_points_lie_on_the_perpendicular_to_the_chord():
    V = np.array([(0.0, 0.0), (0.2, 0.3), (0.5, 0.5), (0.9, 0.2), (1.0, 0.0)])
    pts = tessellate(V, 2, 0.05, 5)
    chord = V[3] - V[1]
    assert len(pts) == 5 and np.array_equal(pts[0], V[2])
    for p in pts[1:]:
        assert abs(np.dot(p - V[2], chord)) < 1e-12
        assert abs(np.linalg.norm(p - V[2]) - 0.05 * round(np.linalg.norm(p - V[2]) / 0.05)) \
            < 1e-12


def test_a_crossing_moves_along_the_axis_only():
    V = np.array([(0.0, 0.0), (0.3, 0.5), (0.6, 0.0), (0.3, -0.5), (0.0, 0.0)])
    pts = tessellate(V, 2, 0.2, 3)
    # leftwards it stops short of the midpoint to the neighbours (0.45) by the
    # margin (10 % of the half gap): at 0.465; rightwards nothing limits it
    assert [p[1] for p in pts] == [0.0, 0.0, 0.0]
    assert [p[0] for p in pts] == pytest.approx([0.6, 0.465, 0.8], abs=1e-12)


CASES = [
    [(0.0, 0.0), (0.1, 0.2), (0.3, 0.3), (0.5, 0.3), (0.7, 0.2), (0.8, 0.0)],
    [(0.0, 0.0), (-0.1, -0.2), (-0.3, -0.3), (-0.5, -0.3), (-0.7, -0.2), (-0.8, 0.0)],
    [(-0.7853, 0.0), (-0.9817, -0.1), (-1.178, -0.1), (-1.3744, -0.1), (-1.5708, 0.0),
     (-1.3744, 0.1), (-1.178, 0.1), (-0.9817, 0.1), (-0.7853, 0.0)],
    [(-0.524, 0.0), (-0.527, -0.001), (-0.530, 0.0), (-0.527, 0.001), (-0.524, 0.0)],
    [(0.0, 0.0), (0.4, 1.0), (0.9, 0.0), (0.7, -0.4), (0.2, 0.0), (0.5, 0.3), (1.0, 0.0)],
]


@pytest.mark.parametrize("mode", ["1d", "2d"])
@pytest.mark.parametrize("vertices", CASES)
def test_clipped_grids_never_give_a_backwards_or_axis_crossing_curve(vertices, mode):
    V = np.array(vertices)
    inner = range(1, V.shape[0] - 1)
    # a spacing far larger than the vertex gaps: everything is clipped
    grids = [tessellate(V, j, 0.7, 3, mode) for j in inner]
    regions = [region(V, j) for j in inner]
    for j, (r1, r2) in enumerate(zip(regions[:-1], regions[1:]), start=1):
        if V[j + 1, 0] > V[j, 0]:
            assert r1.theta_hi < r2.theta_lo
        else:
            assert r2.theta_hi < r1.theta_lo
    # every corner of the clipped grids and a seeded sample of the rest
    rng = np.random.default_rng(7)
    picks = [[len(g) - 1 if (k >> i) & 1 else 1 for i, g in enumerate(grids)] for k in range(8)]
    picks += [[int(rng.integers(len(g))) for g in grids] for _ in range(40)]
    checked = 0
    for pick in picks:
        combo = [g[min(k, len(g) - 1)] for g, k in zip(grids, pick)]
        W = V.copy()
        W[1:-1] = combo
        # (a): neighbours keep their order in theta (no backwards motion)
        order = np.sign(np.diff(V[:, 0]))
        assert np.all(np.sign(np.diff(W[:, 0])) == order)
        # (b), (c): signs of thetadot kept, crossings on the axis
        assert np.all(np.sign(W[:, 1]) == np.sign(V[:, 1]))
        for reg, p in zip(regions, combo):
            assert reg.contains(p)
        for device in ("curved", "flat"):
            assert build_curve(W, device).problems() == [], (device, W.tolist())
        checked += 1
    assert checked > 20
