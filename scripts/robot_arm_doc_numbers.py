"""The derived numbers docs/robot-arm.md quotes from a robot-arm run directory.

    unfalsified-opt run robot-arm --out runs/robot-arm
    python scripts/robot_arm_doc_numbers.py runs/robot-arm

Prints, from summary.json and events.csv: the relaxed levels of each case (median and range of
the `relax` events), the θ̂ settling time and the falsifications of every 0.5 s interval, and
the claim-by-claim comparison with Slotine–Li (RMS error change in per cent per joint, RMS
torques side by side). The comparison table itself is printed by the run.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    args = parser.parse_args()
    cases = json.loads((args.run_dir / "summary.json").read_text(encoding="utf-8"))["cases"]
    with open(args.run_dir / "events.csv", newline="", encoding="utf-8") as handle:
        events = list(csv.DictReader(handle))
    for label, m in cases.items():
        settle = m["theta_settle_time_s"]
        settle = "never within 5 %" if settle is None else f"{settle * 1e3:.0f} ms"
        line = f"{label}: θ̂ within 5 % of θ after each switch (median): {settle}"
        if m["controller"] == "unfalsified":
            levels = np.array([float(e["level"]) for e in events
                               if e["case"] == label and e["kind"] == "relax"])
            line += ("; relaxed levels " + (
                f"median {np.median(levels):.0f}, range {levels.min():.0f}–{levels.max():.0f} "
                f"({levels.size} relaxations)" if levels.size else "none")
                + f"; falsifications per interval {m['falsifications_per_interval']['all']}")
        print(line)
    for suffix in ("ideal", "20Hz", "5Hz"):
        ours, theirs = cases.get(f"unfalsified_{suffix}"), cases.get(f"slotine_li_{suffix}")
        if ours is None or theirs is None:
            continue
        if not theirs["bounded"]:
            print(f"{suffix}: Slotine–Li diverged at {theirs['diverged_at_s']:.3f} s; "
                  f"unfalsified bounded: {ours['bounded']}")
            continue
        change = [100.0 * (a - b) / b
                  for a, b in zip(ours["rms_error_rad"], theirs["rms_error_rad"], strict=True)]
        print(f"{suffix}: RMS error change {change[0]:+.0f} % / {change[1]:+.0f} % "
              "(joint 1 / 2); "
              f"RMS torque {ours['rms_torque_nm'][0]:.0f}/{ours['rms_torque_nm'][1]:.0f} vs "
              f"{theirs['rms_torque_nm'][0]:.0f}/{theirs['rms_torque_nm'][1]:.0f} N·m")


if __name__ == "__main__":
    main()
