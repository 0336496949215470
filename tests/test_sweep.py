"""Sweeps (issue 14): what the tasks are, bad input refused before any task starts, records
that survive interruption, killed workers and crashing draws, on real Dask LocalClusters."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pandas as pd
import pytest

from unfalsified_opt.cluster import Placement
from unfalsified_opt.errors import InvalidInputError, UnknownOptionError
from unfalsified_opt.sweep import Sweep, core
from unfalsified_opt.sweep.records import resolve
from unfalsified_opt.sweep.spec import draw_seeds, make_tasks, parse_axis, parse_distribution
from unfalsified_opt.testing.sweep_fixtures import TOY, toy_config

RUN_DEPENDENT = ["wall_time_s"]  # the only columns that differ between equal runs


def toy_sweep(tmp_path, name="out", *, draws=6, seed=3, calls=None, metrics=("toy.value",),
              **toy):
    if calls is not None:
        toy["calls"] = str(calls)
    config = toy_config(**toy)
    distributions = {"toy.x": {"distribution": "integers", "low": 1, "high": 1000}}
    if isinstance(config["toy"]["x"], float):
        distributions = {"toy.x": {"distribution": "uniform", "low": -2.0, "high": 2.0}}
    return Sweep(config, out=tmp_path / name, draws=draws, seed=seed, metrics=list(metrics),
                 distributions=distributions if draws else {}, runner=TOY)


def comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=RUN_DEPENDENT).reset_index(drop=True)


def n_calls(path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


# ---------------------------------------------------------------------- what the tasks are
def test_axes_lists_and_ranges_are_coerced_to_the_keys_type():
    config = toy_config()
    assert parse_axis("toy.x", "1:3:3", config).values == (1.0, 2.0, 3.0)
    assert parse_axis("toy.x", "1,2", config).values == (1.0, 2.0)  # ints where floats are
    log = parse_axis("toy.x", "0.01:100:5:log", config).values
    np.testing.assert_allclose(log, [0.01, 0.1, 1, 10, 100], rtol=1e-12)
    assert log[0] == 0.01 and log[-1] == 100.0  # the ends exactly as written
    assert parse_axis("toy.delay", [0, 0.5], config).values == (0.0, 0.5)
    ints = {"scenario": "toy", "toy": {"n": 3}}
    assert parse_axis("toy.n", "2:10:5", ints).values == (2, 4, 6, 8, 10)


@pytest.mark.parametrize("spec, message", [
    ("1:2", "lo:hi:n"), ("1:2:x", "integer"), ("1:2:0", "positive integer"),
    ("1:2:2:cubic", "lo:hi:n"), ("0:1:3:log", "lo > 0"), ("1:1:3", "same value"),
    ("nan:1:3", "finite"), ("1,1", "twice"), ("[1, 'a']", "expected float"), ("", "values")])
def test_malformed_axes_are_refused_with_the_reason(spec, message):
    with pytest.raises(InvalidInputError, match=message):
        parse_axis("toy.x", spec, toy_config())


def test_an_integer_key_refuses_a_range_with_fractions():
    with pytest.raises(InvalidInputError, match="integer"):
        parse_axis("toy.n", "1:2:3", {"scenario": "toy", "toy": {"n": 1}})


def test_unknown_keys_are_refused_with_the_closest_names():
    with pytest.raises(UnknownOptionError, match="did you mean toy.delay"):
        parse_axis("toy.dealy", "1,2", toy_config())
    with pytest.raises(UnknownOptionError, match="toy.x"):
        parse_distribution("toy.y", {"distribution": "uniform", "low": 0, "high": 1},
                           toy_config())


@pytest.mark.parametrize("spec, message", [
    ({"distribution": "uniform", "low": 1.0}, "takes low, high"),
    ({"distribution": "gamma", "k": 1}, "unknown distribution"),
    ({"distribution": "uniform", "low": 2.0, "high": 1.0}, "low = 2.0 > high"),
    ({"distribution": "loguniform", "low": 0.0, "high": 1.0}, "low > 0"),
    ({"distribution": "normal", "mean": 0.0, "std": -1.0}, "std"),
    ({"distribution": "integers", "low": 0, "high": 3}, "integer"),
    ({"distribution": "uniform", "low": float("nan"), "high": 1.0}, "finite"),
    ({"low": 0.0, "high": 1.0}, "distribution = NAME")])
def test_malformed_distributions_are_refused(spec, message):
    with pytest.raises(InvalidInputError, match=message):
        parse_distribution("toy.x", spec, toy_config())


def test_a_draw_depends_on_seed_and_index_only():
    config = toy_config()
    dist = [parse_distribution("toy.x", {"distribution": "normal", "mean": 0.0, "std": 1.0},
                               config)]
    three = make_tasks(config, [], dist, 3, seed=7)
    five = make_tasks(config, [], dist, 5, seed=7)
    assert [(t.task_id, t.drawn, t.seed) for t in three] == [
        (t.task_id, t.drawn, t.seed) for t in five[:3]]
    # draw k's generator is SeedSequence(seed, spawn_key=(k, 0)): the k-th spawned child
    children = np.random.SeedSequence(7).spawn(5)
    for k, task in enumerate(five):
        child = np.random.default_rng(children[k].spawn(2)[0])
        assert task.drawn["toy.x"] == child.normal(0.0, 1.0)
        assert task.seed == draw_seeds(7, k)[1]
    assert len({t.seed for t in five}) == 5
    assert make_tasks(config, [], dist, 1, seed=8)[0].drawn != five[0].drawn


def test_relative_normal_scales_each_element():
    config = {"scenario": "toy", "toy": {"q0": [1.0, -2.0]}}
    d = parse_distribution("toy.q0", {"distribution": "relative_normal", "std": 1e-3}, config)
    task = make_tasks(config, [], [d], 1, seed=0)[0]
    q = np.asarray(task.drawn["toy.q0"])
    assert np.all(np.abs(q / [1.0, -2.0] - 1) < 1e-2) and not np.array_equal(q, [1.0, -2.0])


def test_metric_paths_resolve_through_dicts_lists_and_dotted_keys():
    summary = {"a": {"b": [10, {"c": 3}]}, "count_at": {"0.75": 4, "1.5": 2}}
    assert resolve(summary, "a.b.0") == 10
    assert resolve(summary, "a.b.1.c") == 3
    assert resolve(summary, "count_at.0.75") == 4
    assert resolve(summary, "a.b.2") is core.MISSING
    assert resolve(summary, "a.x") is core.MISSING


# ---------------------------------------------------------------------- in this process
def test_grid_times_draws_in_process_with_figures_and_statistics(tmp_path):
    config = toy_config(noise=0.1)
    sweep = Sweep(config, out=tmp_path / "s", vary={"toy.x": "1:2:2", "toy.delay": [0, 0.001]},
                  draws=3, seed=1, metrics=["toy.value", "toy.positive", "toy.label"],
                  distributions={"toy.noise": {"distribution": "uniform", "low": 0.0,
                                               "high": 0.2}}, runner=TOY)
    table = sweep.run(workers=1)
    assert len(table) == 2 * 2 * 3 and (table["status"] == "ok").all()
    assert list(table.columns[:6]) == ["task", "point", "draw", "seed", "toy.x", "toy.delay"]
    # common random numbers: every grid point sees the same draws
    assert table.groupby("draw")["toy.noise"].nunique().eq(1).all()
    expected = table["toy.x"] ** 2  # value = x² + noise·z with z ~ N(0, 1)
    assert np.all(np.abs(table["toy.value"] - expected) < 0.2 * 5)
    assert (tmp_path / "s" / "figures" / "toy.value.png").exists()  # the 2-axis heat map
    saved = pd.read_parquet(tmp_path / "s" / "table.parquet")
    pd.testing.assert_frame_equal(saved, table, check_dtype=False)
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["metrics"]["toy.positive"] == {
        "n": 12, "absent": 0, "kind": "fraction", "true": 12, "fraction": 1.0,
        "ci95": [pytest.approx(0.735, abs=1e-3), 1.0]}
    assert summary["metrics"]["toy.label"]["counts"] == {"x=1.0": 6, "x=2.0": 6}
    assert len(summary["by_point"]) == 4


def test_a_crashing_draw_is_a_record_with_its_error_and_seed(tmp_path):
    sweep = toy_sweep(tmp_path, x=1, fail_at=[], draws=4)
    clean = sweep.run(workers=1)
    bad_x = int(clean.loc[2, "toy.x"])
    failing = toy_sweep(tmp_path, "failing", x=1, fail_at=[bad_x], draws=4)
    table = failing.run(workers=1)
    assert table.loc[2, "status"] == "error"
    assert table.loc[2, "error"] == f"RuntimeError: toy failure at x = {bad_x}"
    assert table.loc[2, "seed"] == clean.loc[2, "seed"]
    record = json.loads((tmp_path / "failing" / "records" / f"{table.loc[2, 'task']}.json")
                        .read_text())
    assert "Traceback" in record["traceback"] and record["seed"] == clean.loc[2, "seed"]
    others = [0, 1, 3]
    pd.testing.assert_frame_equal(comparable(table).loc[others], comparable(clean).loc[others])


def test_interrupted_sweep_resumes_without_recomputing_finished_draws(tmp_path, monkeypatch):
    reference = toy_sweep(tmp_path, "reference", x=1, draws=6).run(workers=1)
    calls = tmp_path / "calls.txt"
    real = core.run_task
    started = []

    def ctrl_c_in_the_fourth_run(*args):
        started.append(args[4])
        if len(started) == 4:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(core, "run_task", ctrl_c_in_the_fourth_run)
    with pytest.raises(KeyboardInterrupt):
        toy_sweep(tmp_path, calls=calls, x=1, draws=6).run(workers=1)
    assert n_calls(calls) == 3
    partial = pd.read_csv(tmp_path / "out" / "table.csv")
    assert list(partial["status"]) == ["ok"] * 3 + ["missing"] * 3
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "out" / "records").iterdir()}
    ran = []
    monkeypatch.setattr(core, "run_task", lambda *a: ran.append(a[4]) or real(*a))
    resumed = toy_sweep(tmp_path, calls=calls, x=1, draws=6).run(workers=1)
    assert ran == list(reference["task"][3:])  # only the missing three ran
    assert n_calls(calls) == 3 + 3
    after = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "out" / "records").iterdir()}
    assert all(after[name] == mtime for name, mtime in before.items())
    pd.testing.assert_frame_equal(comparable(resumed), comparable(reference))
    # more draws on the same folder extend it; the first six are not run again
    ran.clear()
    more = toy_sweep(tmp_path, calls=calls, x=1, draws=8).run(workers=1)
    assert ran == list(more["task"][6:])
    pd.testing.assert_frame_equal(comparable(more).head(6), comparable(reference))


# ---------------------------------------------------------------------- refused up front
def test_bad_input_is_refused_before_any_task_starts(tmp_path):
    calls = tmp_path / "calls.txt"
    with pytest.raises(UnknownOptionError, match="toy.delay"):
        Sweep(toy_config(calls=str(calls)), out=tmp_path / "a", vary={"toy.dely": "1,2"},
              runner=TOY)
    with pytest.raises(InvalidInputError, match="lo:hi:n"):
        Sweep(toy_config(calls=str(calls)), out=tmp_path / "a", vary={"toy.x": "1:2"},
              runner=TOY)
    with pytest.raises(InvalidInputError, match="toy.delay must be"):  # a grid point's config
        Sweep(toy_config(calls=str(calls)), out=tmp_path / "a", vary={"toy.delay": "-1,0"},
              runner=TOY)
    with pytest.raises(InvalidInputError, match="dotted path"):
        Sweep(toy_config(), out=tmp_path / "a", metrics=["toy..value"], runner=TOY)
    started = time.perf_counter()
    with pytest.raises(InvalidInputError, match="tcp://127.0.0.1:9: unreachable"):
        toy_sweep(tmp_path, "a", calls=calls, x=1.0).run(scheduler="tcp://127.0.0.1:9",
                                                          connect_timeout_s=2)
    assert time.perf_counter() - started < 15
    assert n_calls(calls) == 0


def test_a_misspelt_metric_costs_one_run_and_names_the_closest_path(tmp_path):
    calls = tmp_path / "calls.txt"
    sweep = toy_sweep(tmp_path, calls=calls, x=1.0, metrics=["toy.valeu"])
    with pytest.raises(InvalidInputError, match="did you mean toy.value"):
        sweep.run(workers=1)
    assert n_calls(calls) == 1  # the first run, whose summary the paths are checked against
    ran = toy_sweep(tmp_path, calls=calls, x=1.0).run(workers=1)  # the pilot's record is kept
    assert n_calls(calls) == 6 and (ran["status"] == "ok").all()


def test_a_folder_of_another_sweep_or_of_something_else_is_refused(tmp_path):
    toy_sweep(tmp_path, x=1.0, draws=2).run(workers=1)
    with pytest.raises(InvalidInputError, match="holds the records of another sweep"):
        toy_sweep(tmp_path, x=1.0, draws=2, seed=4).run(workers=1)
    with pytest.raises(InvalidInputError, match=r"differs from this one in the configuration "
                       r"\(toy.noise\)"):
        toy_sweep(tmp_path, x=1.0, draws=2, noise=0.5).run(workers=1)
    other = tmp_path / "run"
    other.mkdir()
    (other / "trajectory.npz").write_bytes(b"")
    with pytest.raises(InvalidInputError, match="not a sweep folder"):
        toy_sweep(tmp_path, "run", x=1.0).run(workers=1)


# ---------------------------------------------------------------------- on Dask
@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        yield cluster, client


def test_killed_worker_loses_no_draw_and_changes_no_result(tmp_path, cluster):
    local, client = cluster
    reference = toy_sweep(tmp_path, "reference", x=1, draws=12).run(workers=1)
    calls = tmp_path / "calls.txt"
    sweep = toy_sweep(tmp_path, calls=calls, x=1, draws=12, delay=0.4)
    pids = set(client.run(os.getpid).values())
    killed = []

    def kill_one_while_it_runs():
        deadline = time.monotonic() + 60
        while n_calls(calls) < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        pid = int(calls.read_text().splitlines()[-1].split()[-1])  # it has just started a run
        assert pid in pids
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    killer = threading.Thread(target=kill_one_while_it_runs)
    killer.start()
    table = sweep.run(scheduler=local.scheduler_address)
    killer.join()
    assert killed and (table["status"] == "ok").all()
    assert table.attrs["outcome"].lost == []
    pd.testing.assert_frame_equal(comparable(table), comparable(reference))
    # the task the dead worker was running started twice
    assert n_calls(calls) >= 13


def test_a_raising_draw_on_the_cluster_is_recorded_and_the_rest_complete(tmp_path, cluster):
    local, _ = cluster
    reference = toy_sweep(tmp_path, "reference", x=1, draws=5).run(workers=1)
    bad_x = int(reference.loc[1, "toy.x"])
    table = toy_sweep(tmp_path, x=1, draws=5, fail_at=[bad_x]).run(
        scheduler=local.scheduler_address)
    assert list(table["status"]) == ["ok", "error", "ok", "ok", "ok"]
    assert "toy failure" in table.loc[1, "error"]
    keep = [0, 2, 3, 4]
    pd.testing.assert_frame_equal(comparable(table).loc[keep], comparable(reference).loc[keep])


def test_embedded_local_cluster_gives_the_in_process_spacecraft_monte_carlo():
    """Issue 14: the same per-draw results on 1 worker and on 2 workers (short runs here;
    tests/test_sweep_benchmark.py does the 20 default draws)."""
    from unfalsified_opt.config import apply_overrides, load_config
    from unfalsified_opt.scenarios.spacecraft import monte_carlo

    config = apply_overrides(load_config("spacecraft"), ["simulation.duration=150"])
    one = monte_carlo(config, 3, seed=11)
    two = monte_carlo(config, 3, seed=11, placement=Placement(workers=2))
    assert json.dumps(one, sort_keys=True) == json.dumps(two, sort_keys=True)


def test_cli_sweep_interrupted_by_ctrl_c_resumes(tmp_path):
    out = tmp_path / "sweep"
    command = [sys.executable, "-m", "unfalsified_opt", "sweep", "benchmark-mismatch",
               "--set", "simulation.duration=4", "--draws", "8", "--seed", "2",
               "--metric", "runs.cost33_C3.final_controller", "--out", str(out),
               "--workers", "2", "--quiet", "--no-plot"]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    deadline = time.monotonic() + 120
    records = out / "records"
    while time.monotonic() < deadline and process.poll() is None:
        if records.is_dir() and len(list(records.glob("*.json"))) >= 2:
            break
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
    _, err = process.communicate(timeout=120)
    done = sorted(p.name for p in records.glob("*.json"))
    if process.returncode == 0:  # the sweep finished before the signal landed
        pytest.skip("the sweep finished before Ctrl-C")
    assert process.returncode == 130, err
    assert "run the same command again" in err
    assert 2 <= len(done) < 8
    # (another session editing the package in between would change the code digest)
    resumed = subprocess.run(command[:-4] + ["--workers", "1", "--quiet", "--no-plot",
                                             "--allow-code-change"],
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    table = pd.read_csv(out / "table.csv")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["found_on_disk"] == len(done) and summary["computed_this_run"] == 8 - len(
        done)
    assert (table["status"] == "ok").all() and len(table) == 8


def test_variants_are_an_outer_axis_and_kept_runs_hold_each_runs_outputs(tmp_path):
    sweep = Sweep(toy_config(), out=tmp_path / "v", vary={"toy.delay": [0.0, 0.001]},
                  variants={"small": ["toy.x=1.0"], "large": ["toy.x=3.0", "toy.noise=0.0"]},
                  metrics=["toy.value"], runner=TOY, keep_runs=True)
    table = sweep.run(workers=1)
    assert list(table["variant"]) == ["small", "small", "large", "large"]
    assert list(table["toy.value"]) == [1.0, 1.0, 9.0, 9.0]
    kept = tmp_path / "v" / "runs" / table.loc[2, "task"]
    assert json.loads((kept / "summary.json").read_text())["toy"]["value"] == 9.0
    assert (kept / "events.csv").exists() and (kept / "trajectory.npz").exists()
    assert (tmp_path / "v" / "figures" / "toy.value.png").exists()
    with pytest.raises(UnknownOptionError, match="variant 'bad'"):
        Sweep(toy_config(), out=tmp_path / "w", variants={"bad": ["toy.z=1"]}, runner=TOY)


def test_records_of_other_code_are_not_mixed_in_unless_asked(tmp_path):
    toy_sweep(tmp_path, x=1.0, draws=2).run(workers=1)
    manifest = tmp_path / "out" / "sweep.json"
    document = json.loads(manifest.read_text())
    document["code"] = "0" * 64  # as if the package had changed since
    manifest.write_text(json.dumps(document))
    with pytest.raises(InvalidInputError, match="computed by other code"):
        toy_sweep(tmp_path, x=1.0, draws=2).run(workers=1)
    sweep = toy_sweep(tmp_path, x=1.0, draws=2)
    sweep.allow_code_change = True
    assert sweep.run(workers=1).attrs["outcome"].reused == 2


def test_a_second_sweep_process_on_the_same_folder_is_refused_while_one_runs(tmp_path):
    from unfalsified_opt.sweep.records import RecordStore

    sweep = toy_sweep(tmp_path, x=1.0, draws=2)
    with RecordStore(sweep.out, sweep.manifest()).lock():  # as if another process ran it
        running = f"a sweep is running on it \\(pid {os.getpid()}"
        with pytest.raises(InvalidInputError, match=running):
            toy_sweep(tmp_path, x=1.0, draws=2).run(workers=1)
    assert (sweep.run(workers=1)["status"] == "ok").all()  # free again afterwards
