"""HalfspaceSet without solvers: construction, streaming, membership, forgetting, persistence,
and the rejection of bad input (which must leave the set exactly as it was)."""

from __future__ import annotations

import json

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


def assert_rows_bitwise_equal(first, second) -> None:
    for name in ("G", "c", "w", "norm", "t", "tag"):
        a, b = getattr(first, name), getattr(second, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), name


def slab_membership(A, b, width, theta, tol=0.0) -> bool:
    """|Aθ − b| ≤ width within distance tol, evaluated directly from the original data."""
    excess = np.abs(A @ theta - b) - width
    return bool(np.all(excess <= tol * np.linalg.norm(A, axis=1)))


@pytest.fixture
def populated():
    """A 2-D set with a prior row, two slabs and a half-space, with time stamps and tags."""
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_halfspaces([[1.0, 1.0]], [15.0], t=0.0, prior=True)
    S.add_slabs([[1.0, 0.0], [0.0, 2.0]], [1.0, -1.0], [2.0, 4.0], t=[0.5, 1.0], tag=[0, 1])
    S.add_halfspaces([[3.0, 4.0]], [10.0], t=1.5, tag=2)
    return S


# ---------------------------------------------------------------------------- construction
def test_box_has_dimension_bounds_and_no_rows():
    S = HalfspaceSet.box([0.0, -1.0, 2.0], [4.0, 1.0, 3.0])
    assert S.n == 3
    np.testing.assert_array_equal(S.lower, [0.0, -1.0, 2.0])
    np.testing.assert_array_equal(S.upper, [4.0, 1.0, 3.0])
    assert S.n_constraints == 0 and S.n_prior == 0 and S.level == 1.0
    assert S.contains([2.0, 0.0, 2.5])
    assert not S.contains([4.5, 0.0, 2.5])


def test_box_bounds_are_copies():
    lower = np.array([0.0, 0.0])
    S = HalfspaceSet.box(lower, [1.0, 1.0])
    lower[0] = 5.0
    S.lower[1] = 5.0
    np.testing.assert_array_equal(S.lower, [0.0, 0.0])


def test_box_broadcasts_a_scalar_bound():
    S = HalfspaceSet.box(0.0, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(S.lower, np.zeros(3))
    assert S.n == 3


def test_degenerate_box_holds_its_single_point():
    S = HalfspaceSet.box([1.0, 2.0], [1.0, 2.0])
    assert S.contains([1.0, 2.0])
    assert not S.contains([1.0, 2.0 + 1e-6])


@pytest.mark.parametrize(
    ("lower", "upper", "match"),
    [
        ([0.0, 1.0], [1.0, 0.0], r"lower bound exceeds upper bound at coordinates \[1\]"),
        ([0.0, np.nan], [1.0, 1.0], "lower contains NaN or inf"),
        ([0.0, 0.0], [1.0, np.inf], "upper contains NaN or inf"),
        ([0.0, 0.0], [1.0, 1.0, 1.0], "one length"),
        ([[0.0, 0.0]], [[1.0, 1.0]], "1-D"),
        (["a", 0.0], [1.0, 1.0], "numeric"),
    ],
)
def test_box_rejects_bad_bounds(lower, upper, match):
    with pytest.raises(InvalidInputError, match=match):
        HalfspaceSet.box(lower, upper)


def test_invalid_input_error_is_a_value_error():
    with pytest.raises(ValueError):
        HalfspaceSet.box([1.0], [0.0])


# ---------------------------------------------------------------------------- streaming
def test_add_halfspaces_stores_normalised_rows():
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    index = S.add_halfspaces([[3.0, 4.0]], [10.0], t=2.5, tag=4)
    assert index == slice(0, 1)
    rows = S.rows()
    np.testing.assert_allclose(rows.G, [[0.6, 0.8]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(rows.c, [2.0], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(rows.w, [0.0])
    np.testing.assert_array_equal(rows.norm, [5.0])
    np.testing.assert_array_equal(rows.t, [2.5])
    np.testing.assert_array_equal(rows.tag, [4])
    # Plain half-spaces are hard: the level does not move them.
    np.testing.assert_array_equal(rows.rhs(3.0), rows.c)


def test_add_slabs_stores_two_rows_per_slab():
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    index = S.add_slabs([[0.0, 2.0]], [1.0], [3.0], t=7.0, tag=1)
    assert index == slice(0, 2)
    assert S.n_constraints == 2
    rows = S.rows()
    # |2θ₂ − 1| ≤ 3  ⇔  θ₂ ≤ 0.5 + 1.5 and −θ₂ ≤ −0.5 + 1.5 after dividing by ‖a‖ = 2.
    np.testing.assert_array_equal(rows.G, [[0.0, 1.0], [0.0, -1.0]])
    np.testing.assert_array_equal(rows.c, [0.5, -0.5])
    np.testing.assert_array_equal(rows.w, [1.5, 1.5])
    np.testing.assert_array_equal(rows.norm, [2.0, 2.0])
    np.testing.assert_array_equal(rows.t, [7.0, 7.0])
    np.testing.assert_array_equal(rows.tag, [1, 1])
    assert S.contains([0.0, 2.0]) and S.contains([0.0, -1.0])
    assert not S.contains([0.0, 2.1]) and not S.contains([0.0, -1.1])


def test_scalars_broadcast_over_rows():
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], 0.0, 1.0, t=3.0, tag=5)
    rows = S.rows()
    assert S.n_constraints == 6
    np.testing.assert_array_equal(rows.t, np.full(6, 3.0))
    np.testing.assert_array_equal(rows.tag, np.full(6, 5))
    np.testing.assert_allclose(rows.w, np.repeat([1.0, 1.0, 1 / np.sqrt(2)], 2), rtol=1e-15)


def test_unstamped_rows_have_nan_time_and_tag_minus_one():
    S = HalfspaceSet.box([0.0], [1.0])
    S.add_halfspaces([[1.0]], [0.5])
    assert np.isnan(S.rows().t[0])
    assert S.rows().tag[0] == -1


def test_streaming_past_the_initial_capacity_keeps_every_row():
    rng = np.random.default_rng(20240601)
    n = 3
    S = HalfspaceSet.box(-np.ones(n) * 5, np.ones(n) * 5, capacity=16)
    batches = []
    for k in range(5):
        A = rng.normal(size=(23, n))
        b = rng.normal(size=23)
        width = rng.uniform(1.0, 3.0, size=23)
        S.add_slabs(A, b, width, t=float(k), tag=k)
        batches.append((A, b, width))
    A = np.vstack([batch[0] for batch in batches])
    b = np.concatenate([batch[1] for batch in batches])
    width = np.concatenate([batch[2] for batch in batches])
    assert S.n_constraints == 2 * A.shape[0]

    norm = np.linalg.norm(A, axis=1)
    rows = S.rows()
    np.testing.assert_allclose(rows.G[0::2], A / norm[:, None], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(rows.G[1::2], -A / norm[:, None], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(rows.c[0::2], b / norm, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(rows.w[1::2], width / norm, rtol=1e-14)
    np.testing.assert_array_equal(rows.t, np.repeat(np.arange(5.0), 46))

    for theta in rng.uniform(-5, 5, size=(300, n)):
        assert S.contains(theta, tol=0.0) == slab_membership(A, b, width, theta)


def test_zero_rows_constrain_no_direction():
    S = HalfspaceSet.box([0.0, 0.0], [1.0, 1.0])
    S.add_halfspaces([[0.0, 0.0]], [1.0])
    assert S.contains([0.5, 0.5])
    np.testing.assert_array_equal(S.rows().norm, [1.0])
    S.add_halfspaces([[0.0, 0.0]], [-1.0])  # 0 ≤ −1: nothing satisfies it
    assert not S.contains([0.5, 0.5])
    assert not S.contains([0.0, 1.0])


def test_prior_rows_must_come_before_data_rows(populated):
    assert populated.n_prior == 1
    before = snapshot(populated)
    with pytest.raises(InvalidInputError, match="prior rows must be added before any data row"):
        populated.add_halfspaces([[1.0, 0.0]], [3.0], prior=True)
    assert snapshot(populated) == before


# ---------------------------------------------------------------------------- membership
def test_contains_honours_the_distance_tolerance_relative_to_the_box():
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    assert S.length_scale == 10.0  # the largest half-width: tol means the distance tol · 10
    S.add_halfspaces([[2.0, 0.0]], [2.0])  # θ₁ ≤ 1; the tolerance is a distance, not 2× it
    step = DEFAULT_TOL * S.length_scale
    assert S.contains([1.0 + 0.5 * step, 0.0])
    assert not S.contains([1.0 + 2.0 * step, 0.0])
    assert not S.contains([1.0 + 0.5 * step, 0.0], tol=0.0)
    assert S.contains([1.0 + 0.5e-2, 0.0], tol=1e-3)
    assert not S.contains([1.0 + 2e-2, 0.0], tol=1e-3)
    # The box is checked with the same tolerance.
    assert S.contains([-10.0 - 0.5 * step, 0.0])
    assert not S.contains([-10.0 - 2.0 * step, 0.0])


def test_length_scale_of_degenerate_and_huge_boxes():
    assert HalfspaceSet.box([1.0, -3.0], [1.0, -3.0]).length_scale == 3.0
    assert HalfspaceSet.box([0.0], [0.0]).length_scale == 1.0
    # upper − lower overflows here; the half-width does not.
    assert HalfspaceSet.box([-1e308], [1e308]).length_scale == 1e308


def test_slack_is_the_distance_to_each_row_boundary(populated):
    theta = np.array([0.5, 0.25])
    # Rows: prior θ₁+θ₂ ≤ 15; slab |θ₁ − 1| ≤ 2; slab |2θ₂ + 1| ≤ 4; half-space 3θ₁ + 4θ₂ ≤ 10.
    expected = np.array([
        (15.0 - 0.75) / np.sqrt(2),
        3.0 - 0.5, 0.5 + 1.0,
        (4.0 - 1.0 - 0.5) / 2, (4.0 + 1.0 + 0.5) / 2,
        (10.0 - 1.5 - 1.0) / 5,
    ])
    np.testing.assert_allclose(populated.slack(theta), expected, rtol=1e-14)
    worst, row = populated.worst_violation(theta)
    assert row == int(np.argmin(expected)) and worst == pytest.approx(-expected.min(), rel=1e-14)
    worst_late, row_late = populated.worst_violation(theta, start=5)
    assert row_late == 5 and worst_late == pytest.approx(-expected[5], rel=1e-14)
    assert populated.worst_violation(theta, start=6) == (-np.inf, -1)


def test_violations_report_rows_in_original_units_worst_first():
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_slabs([[2.0, 0.0]], [0.0], [2.0], t=1.5, tag=3)      # |2θ₁| ≤ 2 (‖a‖ = 2)
    S.add_halfspaces([[0.0, 3.0]], [0.0], t=2.0, tag=7)         # 3θ₂ ≤ 0   (‖g‖ = 3)
    theta = np.array([1.5, 0.4])
    records = S.violations(theta)
    assert [r.row for r in records] == [0, 2]
    slab, half = records
    # |2 · 1.5| − 2 = 1 N·m over the bound, i.e. 0.5 in θ units: amount = ‖a‖ · distance.
    assert slab.t == 1.5 and slab.tag == 3 and slab.coordinate == -1
    assert slab.distance == pytest.approx(0.5, abs=1e-15)
    assert slab.amount == pytest.approx(1.0, abs=1e-15)
    assert slab.amount == pytest.approx(2.0 * slab.distance, abs=1e-15)
    assert half.t == 2.0 and half.tag == 7
    assert half.distance == pytest.approx(0.4, abs=1e-15)
    assert half.amount == pytest.approx(1.2, abs=1e-15)
    assert S.violations([0.0, 0.0]) == []


def test_violations_include_box_sides():
    S = HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0])
    S.add_halfspaces([[1.0, 0.0]], [0.5], t=4.0, tag=0)
    records = S.violations([3.0, -1.25])
    assert [(r.row, r.coordinate) for r in records] == [(0, -1), (-1, 0), (-1, 1)]
    assert [r.distance for r in records] == pytest.approx([2.5, 2.0, 0.25], abs=1e-15)
    box_record = records[1]
    assert np.isnan(box_record.t) and box_record.tag == -1
    assert box_record.amount == box_record.distance


def test_violations_tolerance_filters_small_excesses():
    S = HalfspaceSet.box([-10.0], [10.0])  # length scale 10
    S.add_halfspaces([[1.0], [1.0]], [1.0, 0.999])
    assert [r.row for r in S.violations([1.0005])] == [1, 0]
    assert [r.row for r in S.violations([1.0005], tol=2e-4)] == []
    assert [r.row for r in S.violations([1.0015], tol=2e-4)] == [1]


def test_level_scales_only_the_slab_widths():
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0]], [0.0], [1.0])
    S.add_halfspaces([[0.0, 1.0]], [0.5])
    assert not S.contains([1.5, 0.0])
    S.set_level(2.0)
    assert S.level == 2.0
    assert S.contains([1.5, 0.0]) and S.contains([-2.0, 0.5])
    assert not S.contains([0.0, 0.6])  # the hard row is not relaxed
    S.set_level(0.0)
    assert S.contains([0.0, 0.0]) and not S.contains([1e-6, 0.0])
    # Rows streamed in after a level change are evaluated at that level.
    S.set_level(3.0)
    S.add_slabs([[1.0, 0.0]], [1.0], [1.0])  # |θ₁ − 1| ≤ 3 now, not ≤ 1
    assert S.contains([-1.9, 0.0]) and not S.contains([-2.1, 0.0])


@pytest.mark.parametrize("level", [-1.0, np.nan, np.inf])
def test_set_level_rejects_bad_levels(populated, level):
    before = snapshot(populated)
    with pytest.raises(InvalidInputError, match="level must be finite and non-negative"):
        populated.set_level(level)
    assert snapshot(populated) == before


def test_a_pruned_set_refuses_another_level():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 0.0], [1.0, 5.0])  # the wide slab is redundant
    assert S.prune() == 2
    S.set_level(1.0)  # the level it was pruned at stays allowed
    with pytest.raises(PruningError, match="reset"):
        S.set_level(2.0)
    assert S.level == 1.0
    S.reset()
    S.set_level(2.0)
    assert S.level == 2.0


# ---------------------------------------------------------------------------- forgetting
def test_reset_keeps_prior_rows_and_returns_to_the_nominal_level(populated):
    prior = populated.rows()
    populated.set_level(2.5)
    populated.reset()
    assert populated.n_constraints == 1 and populated.n_prior == 1
    assert populated.level == 1.0
    rows = populated.rows()
    np.testing.assert_array_equal(rows.G, prior.G[:1])
    np.testing.assert_array_equal(rows.c, prior.c[:1])
    assert populated.contains([9.0, 5.0]) and not populated.contains([9.0, 6.5])


def test_forget_before_drops_only_earlier_data_rows(populated):
    populated.add_halfspaces([[1.0, 0.0]], [9.0])  # unstamped: never forgotten
    before = populated.rows()
    # Stamps: prior 0.0 | slab 0.5 ×2 | slab 1.0 ×2 | half-space 1.5 | unstamped.
    assert populated.forget_before(1.0) == 2
    keep = np.array([True, False, False, True, True, True, True])
    after = populated.rows()
    for name in ("G", "c", "w", "norm", "t", "tag"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name)[keep])
    assert populated.n_prior == 1
    assert populated.forget_before(1.0) == 0
    assert populated.forget_before(np.inf) == 3
    np.testing.assert_array_equal(populated.rows().t[1:], [np.nan])
    assert populated.n_constraints == 2


def test_forget_before_rejects_nan(populated):
    before = snapshot(populated)
    with pytest.raises(InvalidInputError, match="NaN"):
        populated.forget_before(np.nan)
    assert snapshot(populated) == before
    assert populated.forget_before(-np.inf) == 0


def test_forgetting_restores_membership():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0]], [0.0], [1.0], t=0.0)
    S.add_slabs([[1.0]], [5.0], [1.0], t=1.0)
    assert not S.contains([5.0]) and not S.contains([0.0])
    S.forget_before(0.5)
    assert S.contains([5.0]) and not S.contains([0.0])


# ---------------------------------------------------------------------------- persistence
def test_save_load_round_trip_is_exact(tmp_path, populated):
    populated.add_halfspaces([[0.0, 0.0]], [2.0])  # a zero row
    populated.add_slabs([[1.0, 0.3]], [0.1], [2.0])  # an unstamped slab (NaN time stamps)
    populated.set_level(1.7)
    path = tmp_path / "set.npz"
    populated.save(path)
    loaded = HalfspaceSet.load(path)
    assert_rows_bitwise_equal(loaded.rows(), populated.rows())
    assert snapshot(loaded) == snapshot(populated)
    rng = np.random.default_rng(7)
    for theta in rng.uniform(-11, 11, size=(500, 2)):
        assert loaded.contains(theta) == populated.contains(theta)
        assert loaded.contains(theta, tol=0.0) == populated.contains(theta, tol=0.0)
    np.testing.assert_array_equal(loaded.slack([0.2, 0.3]), populated.slack([0.2, 0.3]))
    # The loaded set streams on like the original.
    loaded.add_halfspaces([[1.0, 0.0]], [0.0])
    assert loaded.n_constraints == populated.n_constraints + 1


def test_save_load_keeps_the_pruning_freeze(tmp_path):
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 0.0], [1.0, 5.0])
    S.prune()
    S.save(tmp_path / "pruned.npz")
    loaded = HalfspaceSet.load(tmp_path / "pruned.npz")
    with pytest.raises(PruningError):
        loaded.set_level(2.0)


def test_saved_file_is_plain_arrays_with_a_json_header(tmp_path, populated):
    populated.save(tmp_path / "set.npz")
    with np.load(tmp_path / "set.npz", allow_pickle=False) as data:
        header = json.loads(str(data["header"]))
        assert data["G"].shape == (populated.n_constraints, 2)
    assert header["format"] == "unfalsified_opt.HalfspaceSet"
    assert header["n_prior"] == 1 and header["level"] == 1.0


def _write_text(path):
    path.write_text("theta,radius\n1,2\n")


def _write_npy(path):
    np.save(path, np.arange(4.0))


def _write_foreign_npz(path):
    np.savez(path, x=np.arange(3.0))


def _write_list_header(path):
    np.savez(path, header=np.array("[1, 2]"), lower=np.zeros(1), upper=np.ones(1),
             G=np.zeros((0, 1)), c=np.zeros(0), w=np.zeros(0), norm=np.zeros(0), t=np.zeros(0),
             tag=np.zeros(0, dtype=np.int64))


def _write_other_format(path):
    HalfspaceSet.box([0.0], [1.0]).save(path)
    with np.load(path) as data:
        arrays = dict(data)
    arrays["header"] = np.array(json.dumps({"format": "something.else", "version": 1}))
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


@pytest.mark.parametrize(
    ("writer", "match"),
    [
        (_write_text, "not a saved HalfspaceSet"),
        (_write_npy, "not a saved HalfspaceSet"),
        (_write_foreign_npz, "not a saved HalfspaceSet"),
        (_write_list_header, "not a saved HalfspaceSet"),
        (_write_other_format, "unsupported format 'something.else'"),
        (None, "not a saved HalfspaceSet"),  # no file at all
    ],
    ids=["text", "npy", "foreign-npz", "list-header", "other-format", "missing"],
)
def test_load_rejects_files_that_are_not_saved_sets(tmp_path, writer, match):
    path = tmp_path / ("file.npy" if writer is _write_npy else "file.npz")
    if writer is not None:
        writer(path)
    with pytest.raises(InvalidInputError, match=match) as info:
        HalfspaceSet.load(path)
    assert str(path) in str(info.value)


# ---------------------------------------------------------------------------- bad input
BAD_UPDATES = {
    "G-columns": (lambda S: S.add_halfspaces([[1.0, 2.0, 3.0]], [1.0]),
                  r"G must have shape \(m, 2\) for a 2-parameter set, got \(1, 3\)"),
    "G-3d": (lambda S: S.add_halfspaces(np.ones((1, 1, 2)), [1.0]), "G must have shape"),
    "G-text": (lambda S: S.add_halfspaces([["a", "b"]], [1.0]), "G must be numeric"),
    "G-nan": (lambda S: S.add_halfspaces([[1.0, 0.0], [np.nan, 1.0]], [1.0, 1.0]),
              r"G contains NaN or inf at \(row, column\) \[\[1, 0\]\]"),
    "G-inf": (lambda S: S.add_halfspaces([[1.0, np.inf]], [1.0]), "G contains NaN or inf"),
    "h-length": (lambda S: S.add_halfspaces([[1.0, 0.0], [0.0, 1.0]], [1.0, 2.0, 3.0]),
                 "h must be a scalar or have length 2, got 3"),
    "h-nan": (lambda S: S.add_halfspaces([[1.0, 0.0]], [np.nan]), "h contains NaN or inf"),
    "h-inf": (lambda S: S.add_halfspaces([[1.0, 0.0]], [np.inf]), "h contains NaN or inf"),
    "h-missing": (lambda S: S.add_halfspaces([[1.0, 0.0]], None), "h is required"),
    "halfspace-t-nan": (lambda S: S.add_halfspaces([[1.0, 0.0]], [1.0], t=np.nan),
                        "t contains NaN or inf"),
    "A-columns": (lambda S: S.add_slabs([[1.0]], [0.0], [1.0]), r"A must have shape \(m, 2\)"),
    "A-nan": (lambda S: S.add_slabs([[1.0, np.nan]], [0.0], [1.0]), "A contains NaN or inf"),
    "A-inf": (lambda S: S.add_slabs([[-np.inf, 0.0]], [0.0], [1.0]), "A contains NaN or inf"),
    "b-length": (lambda S: S.add_slabs([[1.0, 0.0], [0.0, 1.0]], [0.0, 0.0, 0.0], [1.0]),
                 "b must be a scalar or have length 2"),
    "b-nan": (lambda S: S.add_slabs([[1.0, 0.0]], [np.nan], [1.0]), "b contains NaN or inf"),
    "b-2d": (lambda S: S.add_slabs([[1.0, 0.0]], [[0.0]], [1.0]), "b must be a 1-D array"),
    "width-nan": (lambda S: S.add_slabs([[1.0, 0.0]], [0.0], [np.nan]),
                  "width contains NaN or inf"),
    "width-inf": (lambda S: S.add_slabs([[1.0, 0.0]], [0.0], [np.inf]),
                  "width contains NaN or inf"),
    "width-negative": (lambda S: S.add_slabs([[1.0, 0.0], [0.0, 1.0]], [0.0, 0.0], [1.0, -0.5]),
                       r"width must be non-negative, got \[-0.5\] at rows \[1\]"),
    "width-length": (lambda S: S.add_slabs([[1.0, 0.0]] * 3, 0.0, [1.0, 1.0]),
                     "width must be a scalar or have length 3"),
    "t-nan": (lambda S: S.add_slabs([[1.0, 0.0]], [0.0], [1.0], t=np.nan),
              "t contains NaN or inf"),
    "t-inf": (lambda S: S.add_slabs([[1.0, 0.0]], [0.0], [1.0], t=[np.inf]),
              "t contains NaN or inf"),
    "t-length": (lambda S: S.add_slabs([[1.0, 0.0]] * 2, 0.0, 1.0, t=[0.0, 1.0, 2.0]),
                 "t must be a scalar or have length 2"),
    "tag-fraction": (lambda S: S.add_slabs([[1.0, 0.0]], [0.0], [1.0], tag=0.5),
                     "tag must hold integers"),
}


@pytest.mark.parametrize("case", list(BAD_UPDATES), ids=list(BAD_UPDATES))
def test_rejected_updates_leave_the_set_unchanged(populated, case):
    update, match = BAD_UPDATES[case]
    before = snapshot(populated)
    with pytest.raises(InvalidInputError, match=match):
        update(populated)
    assert snapshot(populated) == before


@pytest.mark.parametrize(
    ("theta", "match"),
    [([1.0], "theta must have length 2, got 1"), ([np.nan, 0.0], "theta contains NaN or inf"),
     ([[0.0, 0.0]], "theta must be a 1-D array")],
)
def test_queries_reject_bad_points(populated, theta, match):
    before = snapshot(populated)
    for query in (populated.contains, populated.violations, populated.slack):
        with pytest.raises(InvalidInputError, match=match):
            query(theta)
    assert snapshot(populated) == before
