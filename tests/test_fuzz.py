"""The fuzz campaign in CI: a fixed seed, one set per generator (a few seconds per generator),
every answer checked by the independent oracle. The long run is the documented command

    python -m unfalsified_opt.testing.fuzz --sets 10000 --seed 1 --budget 36000 --json fuzz.json

The campaign must exercise every generator × rule × backend (so that it cannot pass by not
running), and the oracle must be able to fail (checked on answers known to be wrong).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from unfalsified_opt import HalfspaceSet, QuadraticSet, Solution, Status
from unfalsified_opt.testing import fuzz
from unfalsified_opt.testing.oracle import RawPolytope, RawQuadratic

SEED = 0


@pytest.fixture(scope="module")
def campaign():
    return fuzz.run_campaign(len(fuzz.GENERATORS), SEED)


def _report(camp, column):
    bad = [f for f in camp.failures if f.column == column]
    return "\n".join(f"{f.generator}/{f.rule}/{f.backend} index {f.index}: {f.detail}\n  "
                     f"{f.reproduce()}" for f in bad[:20])


def test_campaign_exercises_every_generator_rule_and_backend(campaign):
    expected = set()
    for name, (family, _) in fuzz.GENERATORS.items():
        if family == "polytope":
            expected |= {(name, r, fuzz._name(b)) for r in fuzz.POLYTOPE_RULES
                         for b in fuzz.polytope_backends()}
        else:
            expected |= {(name, r, fuzz._name(b)) for r in fuzz.QUADRATIC_RULES
                         for b in fuzz.quadratic_backends()}
            expected |= {(name, r, fuzz._name(b)) for r in fuzz.QUADRATIC_PRUNE
                         for b in fuzz.quadratic_prune_backends()}
        expected |= {(name, r, fuzz.NO_BACKEND) for r in fuzz.FILE_CHECKS}
    assert campaign.sets == len(fuzz.GENERATORS)
    # a documented SolverBackendError ("raised") is a call that ran, too
    ran = {k for k, row in campaign.counts.items() if row["answers"] + row["raised"] > 0}
    silent = sorted(expected - ran)
    assert not silent, f"cells that gave no answer: {silent[:20]}"
    totals = {c: sum(row[c] for row in campaign.counts.values()) for c in fuzz.COLUMNS}
    # the generators reach both outcomes: certified points and proven-empty answers
    assert totals["certified"] > 0 and totals["empty"] > 0


@pytest.mark.parametrize("column", fuzz.MUST_BE_ZERO)
def test_must_be_zero(campaign, column):
    assert campaign.must_be_zero()[column] == 0, _report(campaign, column)


# ---------------------------------------------------------------------------- the oracle can fail
def test_polytope_oracle_threshold_is_tol_times_L_times_row_norm():
    # box half-width L = 2; row 3θ₁ ≤ 3 (‖g‖ = 3): allowed excess tol·L·‖g‖ = 6e-8 in row units
    raw = RawPolytope([-2.0, -2.0], [2.0, 2.0], [[3.0, 0.0]], [3.0], [0.0])
    assert raw.L == 2.0
    assert not raw.worst_excess([1.0 + 1.9e-8, 0.0], 1e-8)[0]  # 5.7e-8 < 6e-8
    assert raw.worst_excess([1.0 + 2.1e-8, 0.0], 1e-8)[0]      # 6.3e-8 > 6e-8
    assert raw.worst_excess([2.0 + 3e-8, 0.0], 1e-8)[0]        # box side, 3e-8 > 2e-8
    assert raw.worst_excess([np.nan, 0.0], 1e-8)[0]


def test_polytope_oracle_reads_rows_scaled_beyond_float_squares():
    # the 1e200·θ₁ ≤ −1e200: θ = 0 violates it by a distance of 1 (not a zero row)
    raw = RawPolytope([-10.0, -10.0], [10.0, 10.0], [[1e200, 0.0]], [-1e200], [0.0])
    assert raw.worst_excess([0.0, 0.0], 1e-8)[0]
    assert not raw.worst_excess([-1.0, 0.0], 0.0)[0]
    tiny = RawPolytope([-10.0], [10.0], [[1e-300]], [-1e-300], [0.0])
    assert tiny.worst_excess([0.0], 1e-8)[0]


def test_exact_point_on_a_line_without_interior():
    # the zero-width slab: a float point is not on the line, the exact repair is
    a, p = np.array([0.88254, 0.58035]), np.array([-409.15, 160.50])
    raw = RawPolytope([-1e3, -1e3], [1e3, 1e3], [a, -a], [a @ p, -(a @ p)], [0.0, 0.0])
    x = raw.exact_point(1.0, [p])
    assert x is not None and raw.satisfies_exactly(x)
    assert sum(Fraction(float(ai)) * xi for ai, xi in zip(a, x, strict=True)) \
        == Fraction(float(a @ p))
    # empty by a gap: no exact point
    gap = RawPolytope([-1.0], [1.0], [[1.0], [-1.0]], [-0.1, -0.1], [0.0, 0.0])
    assert gap.exact_point() is None


def test_quadratic_oracle_uses_centred_coordinates():
    # the ball of radius 0.1 at 1e4 + 0.5 in the box [1e4 − 1, 1e4 + 1]: 9999.5 is
    # 0.9 outside; in coordinates x = θ − 1e4 the row is x² − x + 0.24, ρ = ‖[[1, −.5],
    # [−.5, .24]]‖_F
    m = 1e4 + 0.5
    raw = RawQuadratic([1e4 - 1], [1e4 + 1], [(np.eye(1), [m], m * m - 0.01)])
    assert raw.origin.tolist() == [1e4] and raw.scale.tolist() == [1.0]
    assert raw.worst_excess([9999.5], 1e-8)[0]
    assert raw.membership([9999.5], 1e-8) == "out"
    assert not raw.worst_excess([m], 1e-8)[0]
    assert raw.exact_point(np.random.default_rng(0)) is not None


def test_a_wrong_certified_answer_is_counted(monkeypatch):
    """A rule that certifies the box centre whatever the rows say must show up as BAD_CERT
    (and one that calls a nonempty set infeasible as REFUTED)."""
    def centre(self, solver=None, **_):
        theta = 0.5 * (self.lower + self.upper)
        return Solution(Status.OPTIMAL, theta, 1.0, "radius", "fake", certified=True,
                        max_violation=0.0)

    def empty(self, theta, solver=None, **_):
        return Solution(Status.INFEASIBLE, None, float("nan"), "distance", "fake")

    monkeypatch.setattr(HalfspaceSet, "chebyshev_center", centre)
    monkeypatch.setattr(HalfspaceSet, "project", empty)
    monkeypatch.setattr(QuadraticSet, "deepest_point", centre)
    camp = fuzz.Campaign(SEED)
    for index, name in enumerate(fuzz.GENERATORS):
        if name in ("extreme_scale", "q_far_box", "interior"):
            fuzz.run_one(camp, name, index)
    bad = {(f.generator, f.rule) for f in camp.failures if f.column == "BAD_CERT"}
    assert ("extreme_scale", "chebyshev") in bad  # θ = 0 violates θ₁ ≤ −1
    assert ("q_far_box", "deepest_point") in bad  # 1e4 lies outside the ball
    refuted = {(f.generator, f.rule) for f in camp.failures if f.column == "REFUTED"}
    assert ("interior", "projection") in refuted


@pytest.mark.parametrize("index, generator", [(77, "thin"), (31, "zero_interior"),
                                              (66, "near_parallel")])
def test_a_lying_backend_cannot_make_a_set_empty(index, generator):
    """Sets of the long campaign (seed 1) on which the chaos backend's false 'infeasible'
    came through projection or least_level although the oracle has an exact point."""
    camp = fuzz.Campaign(1)
    fuzz.run_one(camp, generator, index)
    assert camp.must_be_zero()["REFUTED"] == 0, _report(camp, "REFUTED")
