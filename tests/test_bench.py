"""The benchmark command: the quick sweep writes its files with the documented columns."""

from __future__ import annotations

import csv
import json

from unfalsified_opt.bench import COLUMNS
from unfalsified_opt.cli import main
from unfalsified_opt.sets.halfspace import HalfspaceSet


def test_quick_sweep_writes_csv_json_report_plot_and_captured_events(tmp_path, capsys):
    assert main(["bench", "--quick", "--out", str(tmp_path), "--quiet"]) == 0
    with open(tmp_path / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and list(rows[0]) == COLUMNS
    families = {r["family"] for r in rows}
    assert "synthetic" in families and "robot-arm/ideal" in families
    strategies = {r["strategy"] for r in rows}
    assert {"naive_cvxpy", "cvxpy_dpp", "full", "working_set", "warm", "default"} <= strategies
    assert all(float(r["success_rate"]) == 1.0 for r in rows)
    result = json.loads((tmp_path / "results.json").read_text())
    assert result["machine"]["nproc"] >= 1 and "highspy" in result["machine"]["versions"]
    assert result["headline"] and result["headline"][0]["naive_over_engine"] > 1
    assert result["conformance"] and all(r["outcome"] != "FAILED" for r in result["conformance"])
    # like for like (tie-break off), every strategy and backend finds the same radius
    comparable = [c for c in result["cells"] if c["strategy"] != "default"]
    assert max(c["max_rel_deviation"] for c in comparable) <= 1e-6
    report = (tmp_path / "report.md").read_text()
    assert "Radius agreement" in report and "nproc" not in report
    assert (tmp_path / "time_vs_rows.png").stat().st_size > 0
    events = sorted((tmp_path / "events" / "robot-arm" / "ideal").glob("event_*.npz"))
    assert events
    meta = json.loads(events[0].with_suffix(".json").read_text())
    S = HalfspaceSet.load(events[0])
    assert S.n_constraints == meta["rows"] and len(meta["previous"]) == 4
    # quadratic event problems from a spacecraft run, each selection certified
    quadratic = {c["strategy"]: c for c in result["quadratic"]}
    assert set(quadratic) == {"deepest", "deepest_cold", "projection"}
    assert all(c["events"] >= 1 and c["certified_rate"] == 1.0 for c in quadratic.values())
    assert quadratic["deepest"]["hint_vs_cold_max_rel"] <= 1e-6  # the hint changes speed only
    assert "Quadratic event problems (spacecraft)" in report
