"""Regression tests for issue 9 on HalfspaceSet: normalisation of badly scaled rows (item 2),
prune then forget (item 4), the relative and exact tolerance model (item 5), NaN (item 6), load
validation (item 7) and option validation (item 11).

The oracle is exact rational arithmetic (``fractions``) on the rows *as the user gave them*, or
on the stored rows where the claim is about them; it shares no code with the set."""

from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest

from unfalsified_opt import DEFAULT_TOL, HalfspaceSet, InvalidInputError, PruningError


def snapshot(S: HalfspaceSet) -> dict:
    """Everything observable about a set's stored state, as bytes, for before/after checks."""
    rows = S.rows()
    state = {name: getattr(rows, name).tobytes() for name in ("G", "c", "w", "norm", "t", "tag")}
    state.update(n_constraints=S.n_constraints, n_prior=S.n_prior, level=S.level,
                 lower=S.lower.tobytes(), upper=S.upper.tobytes())
    return state


def exact_dot(g, theta) -> Fraction:
    return sum((Fraction(float(a)) * Fraction(float(b)) for a, b in zip(g, theta, strict=True)),
               Fraction(0))


def raw_contains(G, h, lower, upper, theta) -> bool:
    """θ in {lower ≤ θ ≤ upper, Gθ ≤ h} in exact arithmetic on the raw rows."""
    if any(Fraction(float(t)) < Fraction(float(lo)) or Fraction(float(t)) > Fraction(float(up))
           for t, lo, up in zip(theta, lower, upper, strict=True)):
        return False
    return all(exact_dot(g, theta) <= Fraction(float(b)) for g, b in zip(G, h, strict=True))


def stored_excess(S: HalfspaceSet, i: int, theta) -> Fraction:
    """Exact ĝᵢᵀθ − (ĉᵢ + level·ŵᵢ) of stored row i."""
    rows = S.rows()
    return (exact_dot(rows.G[i], theta) - Fraction(float(rows.c[i]))
            - Fraction(S.level) * Fraction(float(rows.w[i])))


# ---------------------------------------------------------------- item 2: normalisation
@pytest.mark.parametrize("scale", [1e200, 1e-170, 1e300, 1e-300, 2.0**-1070])
def test_badly_scaled_half_space_keeps_its_direction(scale):
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_halfspaces([[scale, 0.0]], [-scale])  # θ₁ ≤ −1, whatever the scale
    rows = S.rows()
    np.testing.assert_array_equal(rows.G, [[1.0, 0.0]])
    np.testing.assert_array_equal(rows.c, [-1.0])
    assert rows.norm[0] == scale
    assert not S.contains([0.0, 0.0])
    assert S.contains([-2.0, 0.0]) and not S.contains([-0.5, 0.0])
    assert [r.row for r in S.violations([0.0, 0.0])] == [0]


@pytest.mark.parametrize("scale", [1e200, 1e-170])
def test_badly_scaled_slab_keeps_its_direction(scale):
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_slabs([[0.0, 3.0 * scale]], [3.0 * scale], [1.5 * scale])  # |θ₂ − 1| ≤ 0.5
    np.testing.assert_array_equal(S.rows().G, [[0.0, 1.0], [0.0, -1.0]])
    assert S.contains([0.0, 1.4]) and S.contains([0.0, 0.6])
    assert not S.contains([0.0, 0.0]) and not S.contains([0.0, 1.6])


def test_rows_scaled_from_1e_minus_250_to_1e250_agree_with_exact_arithmetic():
    rng = np.random.default_rng(20261216)
    n = 3
    lower, upper = -np.ones(n) * 4, np.ones(n) * 4
    G = rng.normal(size=(40, n)) * 10.0 ** rng.uniform(-250, 250, size=(40, 1))
    centre = rng.uniform(-1, 1, size=(40, n))
    h = np.einsum("ij,ij->i", G, centre) + np.abs(G).sum(axis=1) * rng.uniform(0.1, 2, 40)
    S = HalfspaceSet.box(lower, upper)
    S.add_halfspaces(G, h)
    np.testing.assert_allclose(np.linalg.norm(S.rows().G, axis=1), 1.0, rtol=1e-15)
    scale = np.linalg.norm(G / np.abs(G).max(axis=1, keepdims=True), axis=1)
    disagreements = 0
    for theta in rng.uniform(-4.5, 4.5, size=(400, n)):
        # Away from every boundary (relative 1e-9) the stored rows must answer as the raw ones.
        distance = (h / np.abs(G).max(axis=1) - (G / np.abs(G).max(axis=1, keepdims=True))
                    @ theta) / scale
        if np.min(np.abs(distance)) < 1e-9:
            continue
        disagreements += S.contains(theta, tol=0.0) != raw_contains(G, h, lower, upper, theta)
    assert disagreements == 0


@pytest.mark.parametrize(
    ("update", "match"),
    [
        (lambda S: S.add_halfspaces([[1.0, 0.0], [1e-300, 0.0]], [0.0, 1e300]),
         r"rows of G \[1\] cannot be stored normalised"),
        (lambda S: S.add_halfspaces([[1.7e308, 1.7e308]], [0.0]),
         r"rows of G \[0\] cannot be stored normalised"),
        (lambda S: S.add_slabs([[1.0, 0.0], [0.0, 1e-300]], [0.0, 1e300], [1.0, 1.0]),
         r"slabs \(rows of A\) \[1\] cannot be stored normalised"),
        (lambda S: S.add_slabs([[0.0, 1e-300]], [0.0], [1e300]),
         r"slabs \(rows of A\) \[0\] cannot be stored normalised"),
        (lambda S: S.add_slabs([[1.7e308, 1.7e308]], [0.0], [1.0]),
         r"slabs \(rows of A\) \[0\] cannot be stored normalised"),
    ],
    ids=["rhs-overflow", "norm-overflow", "slab-rhs-overflow", "slab-width-overflow",
         "slab-norm-overflow"],
)
@pytest.mark.filterwarnings("error::RuntimeWarning")  # the error names the row; no overflow noise
def test_rows_that_stay_degenerate_after_scaling_are_refused(update, match):
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_slabs([[1.0, 1.0]], [0.0], [1.0], t=0.0)
    before = snapshot(S)
    with pytest.raises(InvalidInputError, match=match):
        update(S)
    assert snapshot(S) == before
    S.add_halfspaces([[1.0, 0.0]], [5.0])  # and the set still streams on
    assert S.n_constraints == 3


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_a_level_that_overflows_a_right_hand_side_is_refused():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0]], [0.0], [1e300])
    before = snapshot(S)
    with pytest.raises(InvalidInputError, match="overflow"):
        S.set_level(1e10)
    assert snapshot(S) == before


def test_zero_slabs_are_constant_rows():
    S = HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0])
    S.add_slabs([[0.0, 0.0]], [0.5], [1.0])  # |0 − 0.5| ≤ 1 holds everywhere
    np.testing.assert_array_equal(S.rows().norm, [1.0, 1.0])
    assert S.contains([0.3, -0.2])
    S.add_slabs([[0.0, 0.0]], [2.0], [1.0])  # |0 − 2| ≤ 1 holds nowhere
    assert not S.contains([0.3, -0.2]) and not S.contains([0.0, 0.0])
    S.set_level(2.0)  # |0 − 2| ≤ 2: holds again
    assert S.contains([0.3, -0.2])


# ---------------------------------------------------------------- item 5: tolerances
FAR_THETA = np.array([9999999999.78481, 10000000000.161394])


def far_set() -> HalfspaceSet:
    S = HalfspaceSet.box([1e10 - 1.0] * 2, [1e10 + 1.0] * 2)  # length scale 1: tol = 1e-8
    S.add_halfspaces([[0.6, 0.8]], [1.4e10])
    return S


def test_membership_far_from_the_origin_is_exact():
    S = far_set()
    excess = stored_excess(S, 0, FAR_THETA)
    # In floating point the violation rounds to below 1e-8; exactly it is about 1e-6.
    assert float(S.slack(FAR_THETA)[0]) >= -DEFAULT_TOL
    assert excess > Fraction(1e-6) * Fraction(9, 10)
    assert not S.contains(FAR_THETA)
    assert not S.certify(FAR_THETA).certified
    assert [r.row for r in S.violations(FAR_THETA, tol=DEFAULT_TOL)] == [0]


def test_contains_matches_exact_arithmetic_at_the_boundary():
    rng = np.random.default_rng(99)
    S = far_set()
    S.add_slabs([[1.0, -1.0], [0.3, 0.7]], [0.25, 1e10], [0.5, 0.4])
    tau = Fraction(DEFAULT_TOL * S.length_scale)
    checked = borderline = 0
    for _ in range(3000):
        x = rng.uniform(1e10 - 1, 1e10 + 1)
        y = (1.4e10 - 0.6 * x) / 0.8 + rng.uniform(-3e-6, 3e-6)
        theta = np.array([x, y])
        if not (1e10 - 1 <= y <= 1e10 + 1):
            continue
        excess = [stored_excess(S, i, theta) for i in range(S.n_constraints)]
        expected = all(e <= tau for e in excess)
        borderline += abs(float(excess[0]) - float(tau)) < 4e-6
        assert S.contains(theta) == expected
        assert S.contains(theta) == (S.violations(theta, tol=DEFAULT_TOL) == [])
        if S.certify(theta).certified:
            assert expected
        checked += 1
    assert checked > 1000 and borderline > 500  # the rounding-sensitive cases were reached


def test_tolerances_are_relative_to_the_box():
    small = HalfspaceSet.box([-1.0], [1.0])
    big = HalfspaceSet.box([-1e6], [1e6])
    for S in (small, big):
        S.add_halfspaces([[1.0]], [0.5])
    assert not small.contains([0.5 + 1e-3])
    assert big.contains([0.5 + 1e-3])  # 1e-3 < tol · L = 1e-2
    assert not big.contains([0.5 + 2e-2])
    assert big.certify([0.5 + 1e-3]).certified and not small.certify([0.5 + 1e-3]).certified


def test_contains_on_the_boundary_and_one_ulp_beyond():
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_halfspaces([[1.0, 1.0]], [1.0])
    on = np.array([0.25, 0.75])
    beyond = np.array([np.nextafter(0.25, 1.0), 0.75])
    assert S.contains(on, tol=0.0)
    assert stored_excess(S, 0, beyond) > 0
    assert not S.contains(beyond, tol=0.0)
    assert S.contains(beyond)  # within the default relative tolerance


# ---------------------------------------------------------------- item 6: NaN
def nan_row_set() -> HalfspaceSet:
    S = HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0])
    S.add_halfspaces([[1.0, 0.0], [0.0, 1.0]], [0.5, 0.5])
    S._G[1, 0] = np.nan  # what a forged file or a bad copy would hold
    return S


def test_a_nan_row_never_passes():
    S = nan_row_set()
    theta = [0.0, 0.0]
    assert not S.contains(theta)
    assert not S.contains(theta, tol=1.0)
    cert = S.certify(theta)
    assert not cert.certified and np.isnan(cert.max_violation)
    records = S.violations(theta)
    assert [r.row for r in records] == [1] and np.isnan(records[0].distance)
    worst, row = S.worst_violation(np.array(theta))
    assert worst == np.inf and row == 1  # a NaN never looks like "not violated"


def test_box_violation_propagates_nan():
    S = HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0])
    assert np.isnan(S.box_violation(np.array([0.0, np.nan])))
    assert np.isnan(S.box_violation(np.array([np.nan, 0.0])))


# ---------------------------------------------------------------- item 4: prune, then forget
def test_prune_then_forget_keeps_membership():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0]], [1.0], t=0.0)
    S.add_halfspaces([[1.0]], [5.0], t=1.0)  # redundant only while θ ≤ 1 is remembered
    unpruned = S.copy()
    assert S.prune() == 0
    for T in (S, unpruned):
        T.forget_before(0.5)
    assert S.contains([3.0]) and not S.contains([7.0]) and not unpruned.contains([7.0])


def test_prune_drops_an_old_row_made_redundant_by_a_newer_one():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0]], [5.0], t=0.0)
    S.add_halfspaces([[1.0]], [1.0], t=1.0)
    assert S.prune() == 1
    np.testing.assert_array_equal(S.rows().t, [1.0])
    S.forget_before(0.5)
    assert not S.contains([3.0])
    S.forget_before(1.5)  # the newer row is gone, and so would be the older one
    assert S.contains([7.0])


def test_unstamped_rows_are_never_forgotten_so_they_can_prove_redundancy():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0]], [1.0])  # unstamped
    S.add_halfspaces([[1.0]], [5.0], t=3.0)
    S.add_halfspaces([[1.0]], [6.0])  # unstamped, redundant by the other unstamped row
    assert S.prune() == 2
    assert S.n_constraints == 1 and np.isnan(S.rows().t[0])


def test_prune_then_any_forget_and_add_keeps_membership_random():
    rng = np.random.default_rng(4)
    grid = np.stack(np.meshgrid(np.linspace(-6, 6, 25), np.linspace(-6, 6, 25)), -1)
    grid = grid.reshape(-1, 2)
    total_dropped = 0
    for trial in range(12):
        S = HalfspaceSet.box([-5.0, -5.0], [5.0, 5.0])
        for k in range(30):
            a = rng.normal(size=2)
            a /= np.linalg.norm(a)
            stamp = None if rng.uniform() < 0.1 else float(rng.integers(0, 12))
            S.add_halfspaces([a], [rng.uniform(0.5, 6.0)], t=stamp, tag=k)
        original = S.copy()
        total_dropped += S.prune()
        extra_a = rng.normal(size=2)
        for T in (S, original):
            T.add_halfspaces([extra_a], [3.0], t=20.0)
        for cutoff in sorted(rng.uniform(0, 13, size=4)):
            for T in (S, original):
                T.forget_before(float(cutoff))
            for tol in (0.0, DEFAULT_TOL):
                for theta in grid:
                    assert S.contains(theta, tol) == original.contains(theta, tol), \
                        (trial, cutoff, theta)
    assert total_dropped > 20  # pruning did something worth checking


def test_prune_keeps_the_level_frozen_and_reset_releases_it():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0]], [0.0], [5.0], t=0.0)
    S.add_slabs([[1.0]], [0.0], [1.0], t=1.0)
    assert S.prune() == 2
    S.forget_before(0.5)
    with pytest.raises(PruningError, match="reset"):
        S.set_level(2.0)
    S.set_level(1.0)
    S.reset()
    S.set_level(2.0)
    assert S.level == 2.0


def test_prune_drops_constant_rows_that_always_hold():
    S = HalfspaceSet.box([-1.0], [1.0])
    S.add_slabs([[0.0]], [-0.5], [1.0], t=5.0)  # |0 + 0.5| ≤ 1: constant, always true
    S.add_halfspaces([[1.0]], [0.5], t=0.0)
    assert S.prune() == 2
    np.testing.assert_array_equal(S.rows().t, [0.0])


# ---------------------------------------------------------------- item 7: load
def saved_arrays(tmp_path) -> dict:
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_halfspaces([[1.0, 1.0]], [15.0], t=0.0, prior=True)
    S.add_slabs([[1.0, 0.0], [0.0, 2.0]], [1.0, -1.0], [2.0, 4.0], t=[0.5, 1.0], tag=[0, 1])
    S.add_halfspaces([[0.0, 0.0]], [2.0])
    S.save(tmp_path / "good.npz")
    with np.load(tmp_path / "good.npz") as data:
        arrays = dict(data)
    arrays["header_dict"] = json.loads(str(arrays.pop("header")))
    return arrays


def write_forged(path, arrays) -> None:
    arrays = dict(arrays)
    header = arrays.pop("header_dict")
    with open(path, "wb") as fh:
        np.savez(fh, header=np.array(json.dumps(header)), **arrays)


def header_edit(**changes):
    def edit(a):
        for key, value in changes.items():
            if value is _DELETE:
                del a["header_dict"][key]
            else:
                a["header_dict"][key] = value
    return edit


def array_edit(name, transform):
    def edit(a):
        a[name] = transform(a[name])
    return edit


_DELETE = object()


def _set_entry(index, value):
    def transform(x):
        x = x.copy()
        x[index] = value
        return x
    return transform


FORGED = {
    "c-length-1": (array_edit("c", lambda x: x[:1]), "c must be a float array of shape"),
    "w-too-long": (array_edit("w", lambda x: np.append(x, 0.0)), "w must be a float array"),
    "G-columns": (array_edit("G", lambda x: x[:, :1]), "G has 1 columns, header n = 2"),
    "G-1d": (array_edit("G", lambda x: x.ravel()), "G must be a float array of 2-D"),
    "lower-length": (array_edit("lower", lambda x: x[:1]), "lower must be a float array"),
    "n-mismatch": (header_edit(n=3), "lower must be a float array of shape"),
    "n-float": (header_edit(n=2.0), "header n must be an integer"),
    "n-bool": (header_edit(n=True), "header n must be an integer"),
    "n-zero": (header_edit(n=0), "header n must be an integer ≥ 1"),
    "n_prior-too-large": (header_edit(n_prior=99), "n_prior = 99 exceeds the 6 stored rows"),
    "n_prior-negative": (header_edit(n_prior=-1), "header n_prior must be an integer ≥ 0"),
    "n_prior-fraction": (header_edit(n_prior=1.5), "header n_prior must be an integer"),
    "G-nan": (array_edit("G", _set_entry((2, 0), np.nan)), r"G holds NaN or inf in rows \[2\]"),
    "c-inf": (array_edit("c", _set_entry(3, np.inf)), r"c holds NaN or inf in rows \[3\]"),
    "w-nan": (array_edit("w", _set_entry(1, np.nan)), r"w holds NaN or inf in rows \[1\]"),
    "norm-nan": (array_edit("norm", _set_entry(1, np.nan)), "norm holds NaN or inf"),
    "norm-inf": (array_edit("norm", _set_entry(1, np.inf)), "norm holds NaN or inf"),
    "norm-zero": (array_edit("norm", _set_entry(1, 0.0)), r"norm is not positive in rows \[1\]"),
    "norm-negative": (array_edit("norm", _set_entry(2, -1.0)), "norm is not positive"),
    "t-inf": (array_edit("t", _set_entry(1, np.inf)), "t holds ±inf"),
    "w-negative": (array_edit("w", _set_entry(1, -0.5)), r"w is negative in rows \[1\]"),
    "G-not-unit": (array_edit("G", _set_entry((1, 0), 0.5)), r"G rows \[1\] are neither unit"),
    "G-slightly-long": (array_edit("G", _set_entry((1, 0), 1.0 + 1e-12)), "neither unit"),
    "zero-row-norm": (array_edit("norm", _set_entry(5, 2.0)), r"zero G rows \[5\] must have"),
    "float-tags": (array_edit("tag", lambda x: x.astype(float)), "tag must be 6 integers"),
    "tag-length": (array_edit("tag", lambda x: x[:2]), "tag must be 6 integers"),
    "prior-relaxable": (array_edit("w", _set_entry(0, 1.0)), "prior rows must be hard"),
    "pruned_level-text": (header_edit(pruned_level="abc"), "pruned_level must be a finite"),
    "pruned_level-nan": (header_edit(pruned_level=float("nan")), "pruned_level must be a finite"),
    "pruned_level-inf": (header_edit(pruned_level=float("inf")), "pruned_level must be a finite"),
    "pruned_level-other": (header_edit(pruned_level=2.0), "pruned_level 2.0 differs from level"),
    "level-text": (header_edit(level="1"), "header level must be a finite number"),
    "level-negative": (header_edit(level=-1.0), "header level must be a finite number"),
    "level-nan": (header_edit(level=float("nan")), "header level must be a finite number"),
    "level-missing": (header_edit(level=_DELETE), r"missing \['level'\]"),
    "header-unknown-key": (header_edit(kind=3), r"unknown \['kind'\]"),
    "lower-above-upper": (array_edit("lower", lambda x: x + 30.0), "lower exceeds upper"),
    "lower-nan": (array_edit("lower", _set_entry(0, np.nan)), "lower/upper contain NaN"),
    "upper-int": (array_edit("upper", lambda x: x.astype(np.int64)), "upper must be a float"),
    "format": (header_edit(format="other"), "unsupported format 'other'"),
    "version-2": (header_edit(version=2), "unsupported format .* version 2"),
    "version-float": (header_edit(version=1.0), "version 1.0"),
    "version-bool": (header_edit(version=True), "version True"),
    "extra-array": (lambda a: a.update(kind=np.zeros(6, dtype=np.int8)), r"unknown \['kind'\]"),
    "missing-array": (lambda a: a.pop("norm"), r"missing \['norm'\]"),
}


@pytest.mark.parametrize("case", list(FORGED), ids=list(FORGED))
def test_load_refuses_forged_files_naming_the_field(tmp_path, case):
    edit, match = FORGED[case]
    arrays = saved_arrays(tmp_path)
    edit(arrays)
    path = tmp_path / "forged.npz"
    write_forged(path, arrays)
    with pytest.raises(InvalidInputError, match=match) as info:
        HalfspaceSet.load(path)
    assert str(path) in str(info.value)


def test_an_unedited_forged_file_loads(tmp_path):
    # The forging round trip itself is faithful: the failures above come from the edits.
    arrays = saved_arrays(tmp_path)
    write_forged(tmp_path / "same.npz", arrays)
    loaded = HalfspaceSet.load(tmp_path / "same.npz")
    assert snapshot(loaded) == snapshot(HalfspaceSet.load(tmp_path / "good.npz"))


@pytest.mark.parametrize("keep", [0.3, 0.6, 0.9])
def test_load_refuses_a_truncated_file(tmp_path, keep):
    saved_arrays(tmp_path)
    data = (tmp_path / "good.npz").read_bytes()
    path = tmp_path / "truncated.npz"
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(InvalidInputError, match="not a saved HalfspaceSet"):
        HalfspaceSet.load(path)


def test_load_refuses_a_corrupted_file(tmp_path):
    saved_arrays(tmp_path)
    data = bytearray((tmp_path / "good.npz").read_bytes())
    for k in range(200, 260):
        data[k] ^= 0xFF
    path = tmp_path / "corrupt.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(InvalidInputError, match="not a saved HalfspaceSet"):
        HalfspaceSet.load(path)


def test_load_refuses_a_header_that_is_not_a_string(tmp_path):
    arrays = saved_arrays(tmp_path)
    arrays.pop("header_dict")
    with open(tmp_path / "h.npz", "wb") as fh:
        np.savez(fh, header=np.arange(3.0), **arrays)
    with pytest.raises(InvalidInputError, match="header is not a JSON string"):
        HalfspaceSet.load(tmp_path / "h.npz")


# ---------------------------------------------------------------- item 11: options
@pytest.fixture
def small():
    S = HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0])
    S.add_slabs([[1.0, 0.0]], [0.0], [0.5], t=0.0, tag=0)
    return S


BAD_OPTIONS = {
    "contains-tol-text": (lambda S: S.contains([0.0, 0.0], tol="x"), "tol must be a non-negative"),
    "contains-tol-nan": (lambda S: S.contains([0.0, 0.0], tol=np.nan), "tol must be finite"),
    "contains-tol-negative": (lambda S: S.contains([0.0, 0.0], tol=-1), "tol must be finite"),
    "contains-tol-inf": (lambda S: S.contains([0.0, 0.0], tol=np.inf), "tol must be finite"),
    "violations-tol-nan": (lambda S: S.violations([3.0, 0.0], tol=np.nan), "tol must be finite"),
    "certify-tol-negative": (lambda S: S.certify([0.0, 0.0], tol=-1.0), "tol must be finite"),
    "certify-complex": (lambda S: S.certify([0.0 + 1j, 0.0]), "theta must be real"),
    "forget-text": (lambda S: S.forget_before("x"), "forget_before time must be a number"),
    "describe-float": (lambda S: S.describe_row(1.5), "row must be an integer"),
    "describe-bool": (lambda S: S.describe_row(True), "row must be an integer"),
    "describe-range": (lambda S: S.describe_row(2), r"row 2 out of range 0\.\.1"),
    "worst-negative": (lambda S: S.worst_violation(np.zeros(2), start=-1),
                       "start must be a non-negative integer"),
    "worst-float": (lambda S: S.worst_violation(np.zeros(2), start=1.0),
                    "start must be a non-negative integer"),
    "worst-length": (lambda S: S.worst_violation(np.zeros(3)), "theta must have length 2"),
    "level-text": (lambda S: S.set_level("x"), "level must be a non-negative number"),
    "slab-complex-A": (lambda S: S.add_slabs(np.array([[1.0 + 1e-3j, 0.0]]), [0.0], [1.0]),
                       "A must be real"),
    "slab-complex-b": (lambda S: S.add_slabs([[1.0, 0.0]], [1j], [1.0]), "b must be real"),
    "halfspace-complex-G": (lambda S: S.add_halfspaces([[1.0, 2j]], [1.0]), "G must be real"),
    "halfspace-complex-h": (lambda S: S.add_halfspaces([[1.0, 0.0]], np.array([1j])),
                            "h must be real"),
    "chebyshev-tol": (lambda S: S.chebyshev_center(tol=-1), "tol must be finite"),
    "is-empty-tol": (lambda S: S.is_empty(tol=-1), "tol must be finite"),
    "prune-tol": (lambda S: S.prune(tol=-1), "tol must be finite"),
    "project-tol": (lambda S: S.project([0.0, 0.0], tol=np.nan), "tol must be finite"),
    "project-margin": (lambda S: S.project([0.0, 0.0], margin=-1e-7), "margin must be finite"),
    "least-level-tol": (lambda S: S.least_level(tol="x"), "tol must be a non-negative"),
    "bounding-box-enlarge": (lambda S: S.bounding_box(enlarge=-1.0), "enlarge must be finite"),
}


@pytest.mark.parametrize("case", list(BAD_OPTIONS), ids=list(BAD_OPTIONS))
def test_bad_options_are_refused_and_change_nothing(small, case):
    call, match = BAD_OPTIONS[case]
    before = snapshot(small)
    with pytest.raises(InvalidInputError, match=match):
        call(small)
    assert snapshot(small) == before


@pytest.mark.parametrize(
    ("make", "match"),
    [(lambda: HalfspaceSet.box([], []), "at least one coordinate"),
     (lambda: HalfspaceSet.box([0.0], [1.0], capacity="many"),
      "capacity must be a positive integer"),
     (lambda: HalfspaceSet.box([0.0 + 1j], [1.0]), "box lower must be real")],
)
def test_bad_construction_is_refused(make, match):
    with pytest.raises(InvalidInputError, match=match):
        make()


def test_worst_violation_accepts_numpy_integers_and_starts_past_the_end(small):
    assert small.worst_violation(np.zeros(2), start=np.int64(1))[1] == 1
    assert small.worst_violation(np.zeros(2), start=5) == (-np.inf, -1)


def test_prune_strict_check_covers_the_rounding_far_from_the_origin():
    # A row that cuts a corner of the box by about 1.6e-6, where computing its maximum over the
    # box in floating point errs by about 1e-6: a fixed 1e-12 margin called it redundant.
    lower = [9999999999.091991, 10000000000.495937]
    upper = [9999999999.63333, 10000000002.126207]
    S = HalfspaceSet.box(lower, upper)
    S.add_halfspaces([[0.7071067811864804, -0.7071067811866146]], [-0.6112997716396076], t=0.0)
    corner = np.array([upper[0], lower[1]])
    assert stored_excess(S, 0, corner) > Fraction(1e-6)
    assert not S.contains(corner, tol=0.0)
    assert S.prune() == 0
    assert not S.contains(corner, tol=0.0)


def test_prune_then_forget_on_far_scaled_near_parallel_rows():
    # The generators property tests tend to assume away: a box far from the origin, rows scaled
    # by 10**U(−150, 150), duplicated and nearly parallel rows, and probes on the boundaries.
    rng = np.random.default_rng(77)
    total_dropped = 0
    for trial in range(6):
        centre = rng.uniform(-1e9, 1e9, size=2)
        S = HalfspaceSet.box(centre - 3.0, centre + 3.0)
        rows, rhs = [], []
        for _ in range(12):
            a = rng.normal(size=2)
            a /= np.linalg.norm(a)
            offset = rng.uniform(0.5, 4.0)
            for twist in (0.0, 1e-9, 0.0):  # a duplicate and a nearly parallel copy
                g = a + twist * rng.normal(size=2)
                rows.append(g * 10.0 ** rng.uniform(-150, 150))
                rhs.append((g @ centre + offset * np.linalg.norm(g)) * rows[-1][0] / g[0])
        stamps = rng.integers(0, 10, size=len(rows)).astype(float)
        S.add_halfspaces(np.array(rows), np.array(rhs), t=stamps)
        original = S.copy()
        total_dropped += S.prune()
        probes = centre + rng.uniform(-3.2, 3.2, size=(150, 2))
        G = original.rows().G
        h = original.rows().c
        on_rows = [centre + x for x in rng.uniform(-3, 3, size=(50, 2))]
        for i, p in zip(rng.integers(0, len(G), size=50), on_rows, strict=True):
            probes = np.vstack([probes, p + (h[i] - G[i] @ p) * G[i]])  # onto row i's boundary
        for cutoff in (0.0, 3.5, 7.5, 11.0):
            for T in (S, original):
                T.forget_before(cutoff)
            for p in probes:
                for tol in (0.0, DEFAULT_TOL):
                    assert S.contains(p, tol) == original.contains(p, tol), (trial, cutoff, p)
    assert total_dropped > 0


def test_a_point_on_a_side_of_a_far_box_is_certified_and_one_ulp_beyond_is_not():
    # lower − θ is one subtraction: exact on the side, so its rounding bound is relative to the
    # result, not to |θ| ≈ 1e10 (eps·|θ| ≈ 2e-6 exceeded tol · L = 1e-8 and refused the side).
    S = HalfspaceSet.box([1e10 - 1.0, -1.0], [1e10 + 1.0, 1.0])
    on_side = np.array([1e10 - 1.0, 0.5])
    cert = S.certify(on_side)
    assert cert.certified and cert.max_violation == 0.0
    assert S.contains(on_side, tol=0.0)
    beyond = np.array([np.nextafter(1e10 - 1.0, 0.0), 0.5])  # about 1.9e-6 outside
    assert not S.certify(beyond).certified and not S.contains(beyond)
    assert [(r.row, r.coordinate) for r in S.violations(beyond)] == [(-1, 0)]
