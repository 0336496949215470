"""The measured numbers of docs/engine.md that no benchmark report holds.

    python scripts/engine_doc_numbers.py            # about 20 s

Prints: the per-sample cost of streaming one robot-arm sample (two slabs, four parameters) with
``add_slabs``; the time per working-set solve of DAQP and Clarabel on Chebyshev events of
synthetic robot-arm-shaped slab sets (n = 4, 1,000 slabs, seed 2026); and how tight the
LP-dual bounds of ``bounding_box`` are with each backend's multipliers, against the exact box
from HiGHS on all rows. Times are wall times on a shared machine: read them as magnitudes.
"""

from __future__ import annotations

import timeit

import numpy as np

from unfalsified_opt import HalfspaceSet
from unfalsified_opt.plants.two_link_arm import ArmParameters, regressor
from unfalsified_opt.testing.streams import slab_set


def per_sample_add() -> float:
    rng = np.random.default_rng(2026)
    S = HalfspaceSet.box(-100 * np.ones(4), 100 * np.ones(4), capacity=1 << 20)
    theta = ArmParameters().theta()
    samples = [regressor(*rng.normal(size=(3, 2))) for _ in range(1000)]
    torques = [Y @ theta for Y in samples]
    width = np.array([2.0, 4.0])
    k = iter(range(10**9))

    def one():
        i = next(k) % 1000
        S.add_slabs(samples[i], torques[i], width, t=0.001 * i, tag=[0, 1])

    return min(timeit.repeat(one, number=2000, repeat=5)) / 2000


def per_solve(backend: str, events) -> float:
    times, solves = 0.0, 0
    for S, previous in events:
        sol = S.chebyshev_center(backend, previous=previous)
        times += sol.solve_time
        solves += sol.n_solves
    return times / solves


def box_tightness(backend: str, events) -> float:
    """Largest relative gap of the proven box bounds to the exact ones (HiGHS, all rows)."""
    worst = 0.0
    for S, _ in events:
        exact = S.bounding_box("highs", tol=1e-12)
        proven = S.bounding_box(backend)
        width = exact.upper - exact.lower
        gap = np.maximum(exact.lower - proven.lower, proven.upper - exact.upper) / width
        worst = max(worst, float(np.max(np.abs(gap))))
    return worst


def main() -> None:
    rng = np.random.default_rng(2026)
    events = []
    for _ in range(10):
        S, *_, theta_true = slab_set(rng, 4, 1000)
        events.append((S, theta_true + rng.normal(scale=0.5, size=4)))
    print(f"add_slabs, one robot-arm sample (2 slabs x 4 parameters): "
          f"{per_sample_add() * 1e6:.1f} us")
    for backend in ("daqp", "clarabel"):
        print(f"{backend}: {per_solve(backend, events) * 1e3:.3f} ms per working-set solve; "
              f"bounding-box bounds within {box_tightness(backend, events):.1e} (relative to the "
              "box width) of the exact ones")


if __name__ == "__main__":
    main()
