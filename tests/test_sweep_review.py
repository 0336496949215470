"""Adversarial review of the sweep engine (issue 14, docs/sweeps.md).

Each test but the guards at the end showed one defect when it was written (as a strict xfail);
the defects are fixed and the tests now guard the fixes.
The oracles avoid the library's own code where they can: the toy scenario's value is x² (no
noise), so a row's metric can be checked against its own axis or drawn value by arithmetic.
The few plain tests guard behaviour that held under attack.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import subprocess
import sys
import textwrap
import time
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest

from unfalsified_opt.cli import main
from unfalsified_opt.errors import InvalidInputError
from unfalsified_opt.outputs import EventTable
from unfalsified_opt.scenarios.base import Scenario, ScenarioResult
from unfalsified_opt.sweep import Sweep
from unfalsified_opt.sweep.spec import make_tasks, parse_axis, parse_distribution
from unfalsified_opt.testing.sweep_fixtures import TOY, toy_config

UNIFORM_X = {"toy.x": {"distribution": "uniform", "low": -2.0, "high": 2.0}}


def _calls(path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


def _scenario(summary_of_toy) -> Scenario:
    """A scenario whose summary is ``summary_of_toy(config["toy"])`` (in-process runs only)."""

    def simulate(config, context):
        return ScenarioResult(summary=summary_of_toy(config["toy"]),
                              trajectories={"t": np.zeros(1)}, trajectory_keys=["t"],
                              events=EventTable(("t",)), report="")

    return Scenario(check_config=lambda config: None, simulate=simulate)


# ---------------------------------------------------------------------- identity and resume
def test_reordered_variants_never_reuse_another_variants_records(tmp_path):
    def sweep(variants):
        return Sweep(toy_config(), out=tmp_path / "v", variants=variants, metrics=["toy.value"],
                     runner=TOY)

    sweep({"one": ["toy.x=1.0"], "three": ["toy.x=3.0"]}).run(workers=1)
    try:
        table = sweep({"three": ["toy.x=3.0"], "one": ["toy.x=1.0"]}).run(workers=1)
    except InvalidInputError:
        return  # refusing the folder as another sweep's is correct too
    expected = {"one": 1.0, "three": 9.0}  # x², no noise
    assert {v: table.loc[table["variant"] == v, "toy.value"].item() for v in expected} == (
        expected)


def test_a_record_of_another_sweep_copied_in_is_not_taken_as_this_sweeps(tmp_path):
    def sweep(name, seed):
        return Sweep(toy_config(), out=tmp_path / name, draws=2, seed=seed,
                     metrics=["toy.value"], distributions=UNIFORM_X, runner=TOY)

    sweep("a", 3).run(workers=1)
    sweep("b", 4).run(workers=1)
    name = "p00000-d000000.json"
    (tmp_path / "b" / "records" / name).write_bytes(
        (tmp_path / "a" / "records" / name).read_bytes())
    try:
        table = sweep("b", 4).run(workers=1)
    except InvalidInputError:
        return  # refusing the foreign record is correct too
    np.testing.assert_allclose(table["toy.value"], table["toy.x"] ** 2, rtol=1e-12)


def test_the_same_distribution_written_with_int_or_float_bounds_is_the_same_sweep(tmp_path):
    def sweep(low, high):
        return Sweep(toy_config(), out=tmp_path / "s", draws=3, seed=1, metrics=["toy.value"],
                     distributions={"toy.x": {"distribution": "uniform", "low": low,
                                              "high": high}}, runner=TOY)

    first, second = sweep(0, 1), sweep(0.0, 1.0)
    assert [t.drawn for t in first.tasks] == [t.drawn for t in second.tasks]  # same draws
    first.run(workers=1)
    table = second.run(workers=1)
    assert table.attrs["outcome"].computed == 0


# ---------------------------------------------------------------------- records and the table
def test_the_table_of_a_run_equals_the_table_rebuilt_from_its_records(tmp_path):
    runner = _scenario(lambda toy: {"toy": {"pair": (toy["x"], 2.0), "value": toy["x"]}})

    def sweep():
        return Sweep(toy_config(), out=tmp_path / "s", vary={"toy.x": [1.0, 2.0]},
                     metrics=["toy.pair", "toy.value"], runner=runner)

    sweep().run(workers=1, plot=False)
    fresh = (tmp_path / "s" / "table.csv").read_text()
    rebuilt = sweep().run(workers=1, plot=False)
    assert rebuilt.attrs["outcome"].computed == 0
    assert (tmp_path / "s" / "table.csv").read_text() == fresh


def test_a_seed_the_sweep_accepts_does_not_break_the_table(tmp_path):
    seed = 2**64  # numpy.random.SeedSequence takes it
    try:
        sweep = Sweep(toy_config(), out=tmp_path / "s", seed=seed, metrics=["toy.value"],
                      runner=TOY)
    except InvalidInputError:
        return  # refusing the seed up front is correct too
    sweep.run(workers=1, plot=False)
    assert pd.read_csv(tmp_path / "s" / "table.csv")["status"].tolist() == ["ok"]


def test_a_run_killed_while_writing_the_manifest_can_be_run_again(tmp_path):
    out = tmp_path / "s"
    # the process dies at its first rename (the manifest's): what SIGKILL at that instant leaves
    script = textwrap.dedent(f"""
        import os
        from unfalsified_opt.sweep import Sweep
        from unfalsified_opt.testing.sweep_fixtures import TOY, toy_config
        os.replace = lambda *args: os._exit(9)
        Sweep(toy_config(), out={str(out)!r}, metrics=["toy.value"], runner=TOY).run(workers=1)
    """)
    killed = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert killed.returncode == 9 and not (out / "sweep.json").exists()
    table = Sweep(toy_config(), out=out, metrics=["toy.value"], runner=TOY).run(workers=1)
    assert table["status"].tolist() == ["ok"]


def test_a_temporary_record_left_by_a_kill_is_ignored(tmp_path):
    """Held: a half-written record (what SIGKILL mid-write leaves) is not read as a record."""
    def sweep():
        return Sweep(toy_config(), out=tmp_path / "s", draws=2, metrics=["toy.value"],
                     distributions=UNIFORM_X, runner=TOY)

    sweep().run(workers=1)
    records = tmp_path / "s" / "records"
    (records / "p00000-d000000.json").unlink()
    (records / ".p00000-d000000.json.99999.tmp").write_text('{"task": "p00000-d0')
    table = sweep().run(workers=1)
    assert table.attrs["outcome"].computed == 1 and table.attrs["outcome"].unreadable == []
    np.testing.assert_allclose(table["toy.value"], table["toy.x"] ** 2, rtol=1e-12)


# ---------------------------------------------------------------------- failing tasks
def _exit_at_two(toy):
    if toy["x"] == 2.0:
        sys.exit(3)  # a scenario (or a library it calls) that exits
    return {"toy": {"value": toy["x"] ** 2}}


def test_a_draw_that_calls_sys_exit_is_an_error_record_and_the_sweep_goes_on(tmp_path):
    sweep = Sweep(toy_config(), out=tmp_path / "s", vary={"toy.x": [1.0, 2.0, 3.0]},
                  metrics=["toy.value"], runner=_scenario(_exit_at_two))
    try:
        table = sweep.run(workers=1, plot=False)
    except SystemExit:
        pytest.fail("SystemExit from one draw ended the sweep")
    assert table["status"].tolist() == ["ok", "error", "ok"]
    assert table["toy.value"].tolist()[::2] == [1.0, 9.0]


def test_a_misspelt_metric_costs_one_good_run_even_when_the_first_task_fails(tmp_path):
    calls = tmp_path / "calls.txt"
    config = toy_config(x=1, calls=str(calls))
    integers = {"toy.x": {"distribution": "integers", "low": 1, "high": 1000}}
    probe = Sweep(config, out=tmp_path / "probe", draws=6, seed=5, distributions=integers,
                  runner=TOY)
    first, second = (t.drawn["toy.x"] for t in probe.tasks[:2])
    assert first != second
    config["toy"]["fail_at"] = [first]
    sweep = Sweep(config, out=tmp_path / "s", draws=6, seed=5, metrics=["toy.valeu"],
                  distributions=integers, runner=TOY)
    with pytest.raises(InvalidInputError, match="toy.valeu"):
        sweep.run(workers=1, plot=False)
    assert _calls(calls) <= 2  # the failing first task, then one that gives a summary


# ---------------------------------------------------------------------- bad input up front
def test_a_range_with_a_huge_count_is_refused_as_bad_input():
    with pytest.raises(InvalidInputError, match="toy.x"):
        parse_axis("toy.x", "0:1:100000000000000000000", toy_config())


def test_an_integer_key_refuses_a_large_range_with_fractions():
    config = {"scenario": "toy", "toy": {"n": 3}}
    assert Fraction(0 + 1_000_000_001, 2).denominator == 2  # the middle point, exactly
    with pytest.raises(InvalidInputError, match="integer"):
        parse_axis("toy.n", "0:1000000001:3", config)


def test_an_axis_given_as_a_list_of_numpy_floats_is_accepted():
    values = list(np.linspace(0.5, 1.5, 3))
    assert all(isinstance(v, float) for v in values)  # np.float64 is a float
    assert parse_axis("toy.x", values, toy_config()).values == (0.5, 1.0, 1.5)


@pytest.mark.parametrize("spec", [
    {"distribution": "integers", "low": 0, "high": 1e300},
    {"distribution": "uniform", "low": -1e308, "high": 1e308}],
    ids=["integers-beyond-int64", "uniform-overflowing-range"])
def test_distributions_numpy_cannot_draw_are_refused_as_bad_input(tmp_path, spec):
    key = "toy.n" if spec["distribution"] == "integers" else "toy.x"
    config = {"scenario": "toy", "toy": {"n": 3, "x": 1.0}}
    with pytest.raises(InvalidInputError, match=key):
        Sweep(config, out=tmp_path / "s", draws=1, distributions={key: spec},
              runner=_scenario(lambda toy: {}))


def test_relative_normal_on_an_integer_key_keeps_it_an_integer_or_is_refused():
    config = {"scenario": "toy", "toy": {"n": 10}}
    try:
        d = parse_distribution("toy.n", {"distribution": "relative_normal", "std": 0.1}, config)
    except InvalidInputError:
        return
    drawn = [t.drawn["toy.n"] for t in make_tasks(config, [], [d], 5, seed=0)]
    assert all(type(v) is int for v in drawn), drawn


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:notaport", "foo://127.0.0.1:9",
                                     "tcp://"])
def test_a_malformed_scheduler_address_is_refused_as_bad_input(tmp_path, address):
    sweep = Sweep(toy_config(), out=tmp_path / "s", metrics=["toy.value"], runner=TOY)
    started = time.perf_counter()
    with pytest.raises(InvalidInputError, match="scheduler"):
        sweep.run(scheduler=address, connect_timeout_s=2)
    assert time.perf_counter() - started < 10


def test_cli_malformed_scheduler_address_exits_2_with_one_line(tmp_path, capsys):
    code = main(["sweep", "benchmark-mismatch", "--set", "simulation.duration=4",
                 "--metric", "runs.cost33_C3.final_controller", "--out", str(tmp_path / "s"),
                 "--scheduler", "tcp://127.0.0.1:notaport", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "scheduler" in err[0]


@pytest.mark.parametrize("timeout", [math.nan, -1.0], ids=["nan", "negative"])
def test_a_connect_timeout_that_is_not_a_positive_number_is_refused(tmp_path, timeout):
    sweep = Sweep(toy_config(), out=tmp_path / "s", metrics=["toy.value"], runner=TOY)
    with pytest.raises(InvalidInputError, match="timeout"):
        sweep.run(scheduler="tcp://127.0.0.1:9", connect_timeout_s=timeout)


# ---------------------------------------------------------------------- lost tasks on Dask
@pytest.fixture(scope="module")
def fragile_cluster():
    """2 workers; a task is given up the first time a worker dies running it, so a lost task
    takes one kill instead of four."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=":0")
    with cluster, Client(cluster) as client:
        # workers import the sweep code once here, not inside the timed test
        client.run(importlib.import_module, "unfalsified_opt.sweep.core")
        client.run(importlib.import_module, "unfalsified_opt.testing.sweep_fixtures")
        yield cluster, client


def test_a_task_killed_with_its_worker_is_recognised_as_lost(fragile_cluster):
    from distributed import wait
    from distributed.scheduler import KilledWorker

    from unfalsified_opt.cluster import _lost

    _, client = fragile_cluster
    client.wait_for_workers(2, timeout=60)
    future = client.submit(os._exit, 1, pure=False)  # the worker running it dies
    wait([future], timeout=60)
    assert isinstance(future.exception(), KilledWorker)
    assert [_lost(future) for _ in range(20)] == [True] * 20


def test_run_context_map_never_returns_a_hole_for_a_lost_task(monkeypatch):
    """``run_tasks`` reports a task lost more often than Dask retries in ``TaskRun.lost``,
    without calling ``on_result`` (its documented contract); stand in for a cluster that lost
    the last call."""
    from unfalsified_opt.cluster import TaskRun
    from unfalsified_opt.scenarios import base

    def lose_the_last(function, tasks, *, on_result, **options):
        run = TaskRun()
        for key, args in tasks[:-1]:
            on_result(key, function(*args))
            run.done += 1
        run.lost.append(tasks[-1][0])
        return run

    monkeypatch.setattr(base, "run_tasks", lose_the_last)
    try:
        results = base.RunContext("review", None, 0, True).map(abs, [(-1,), (-2,)], "calls")
    except Exception:
        return  # refusing to return a partial list is correct
    assert results == [1, 2]


# ---------------------------------------------------------------------- held
def test_draw_values_follow_seed_sequence_children_whatever_the_number_of_draws():
    """Held: draw k's value comes from SeedSequence(S, spawn_key=(k, 0)), computed here
    without the library, for 2 and 7 draws alike."""
    config = toy_config()
    d = parse_distribution("toy.x", UNIFORM_X["toy.x"], config)
    for n in (2, 7):
        for k, task in enumerate(make_tasks(config, [], [d], n, seed=11)):
            rng = np.random.default_rng(np.random.SeedSequence(11, spawn_key=(k, 0)))
            assert task.drawn["toy.x"] == rng.uniform(-2.0, 2.0)


def test_boolean_metrics_get_the_exact_clopper_pearson_interval(tmp_path):
    """Held: 2 of 3 true gives the exact interval, here from the beta quantiles."""
    from scipy.stats import beta

    sweep = Sweep(toy_config(), out=tmp_path / "s", vary={"toy.x": [-1.0, 1.0, 2.0]},
                  metrics=["toy.big"],
                  runner=_scenario(lambda toy: {"toy": {"big": toy["x"] > 0}}))
    sweep.run(workers=1, plot=False)
    stats = json.loads((tmp_path / "s" / "summary.json").read_text())["metrics"]["toy.big"]
    assert stats["true"] == 2 and stats["n"] == 3
    np.testing.assert_allclose(stats["ci95"], [beta.ppf(0.025, 2, 2), beta.ppf(0.975, 3, 1)],
                               rtol=1e-9)
