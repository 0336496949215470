"""Every installed solver backend through every check of the conformance kit (one test)."""

from __future__ import annotations

import pytest

from unfalsified_opt.testing.conformance import ConformanceFailure, conformance_cases, run_case

CASES = conformance_cases()


@pytest.mark.parametrize("backend_name, check, known_difference",
                         [case[1:] for case in CASES], ids=[case[0] for case in CASES])
def test_backend_conforms(backend_name, check, known_difference):
    if known_difference is None:
        run_case(backend_name, check)
        return
    # A recorded difference must still show, and only as an honest failure: a ConformanceFailure
    # raised by the kit's status checks, not a wrong point passed off as certified.
    with pytest.raises(ConformanceFailure, match="expected a certified solution"):
        run_case(backend_name, check)


def test_every_installed_backend_is_covered():
    names = {case[1] for case in CASES}
    assert {"daqp", "clarabel", "highs", "osqp", "cvxpy"} <= names
