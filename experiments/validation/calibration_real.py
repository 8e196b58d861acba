"""Calibration against measured records with `jaxmps calibrate` (run them with --run; about
1.5 h on this loaded 2-core machine):

    jaxmps calibrate experiments/validation/cases/lobovsky.toml --probe sensor1 \\
        --fit shift_coefficient=0.002:0.05 --fit time_offset=-0.03:0.03 --t-end 0.6 \\
        --iterations 8 --lr 0.15 --smooth 0.005 --truncate 50 \\
        --out experiments/validation/results/calibrate_lobovsky
    jaxmps calibrate experiments/validation/cases/akyildiz_calibration.toml \\
        --fit motion.amplitude=0.02:0.12 --fit motion.phase=-3.14159:3.14159 --t-end 1.6 \\
        --iterations 4 --lr 0.3 --smooth 0.1 --truncate 50 \\
        --out experiments/validation/results/calibrate_akyildiz

Lobovsky et al. (2014) H = 0.3 m: the shifting coefficient C and a time offset fitted to
pressure sensor 1 over the first 0.6 s (T = t sqrt(g/H) < 3.4: the impact and the start of the
plateau); sensors 2 and 3 (not fitted) are the check. Akyildiz & Unal (2006): pitch amplitude
and phase fitted to transducer 2 over 1.6 s (the gauge height is inferred from the record's
mean; see the case file). Without --run, collects the two summary.json files into
experiments/validation/results/calibration_real.{md,csv}: per probe, whether it was fitted and its
RMS
error (also relative to the record's standard deviation) before and after, with the fitted
values and the cost.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys

from experiments.validation import RESULTS, write_table


def commands() -> list[str]:
    text, out, current = __doc__.split("\n\n")[1].splitlines(), [], ""
    for line in text:
        current += " " + line.strip().rstrip("\\").strip()
        if not line.rstrip().endswith("\\"):
            out.append(current.strip())
            current = ""
    return [c for c in out if c]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--run", action="store_true", help="run the calibrations first")
    args = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if args.run:
        for cmd in commands():
            argv = shlex.split(cmd)
            subprocess.run(
                [sys.executable, "-m", "jaxmps.app.cli", *argv[1:]], cwd=root, check=True
            )
    rows = []
    for case in ("lobovsky", "akyildiz"):
        path = os.path.join(RESULTS, f"calibrate_{case}", "summary.json")
        if not os.path.exists(path):
            print(f"{path}: not there (run with --run)")
            continue
        with open(path) as f:
            s = json.load(f)
        fitted = ", ".join(f"{k} = {v:.4g}" for k, v in s["values"].items())
        start = ", ".join(f"{k} = {v:.4g}" for k, v in s["start"].items())
        for probe, e in s["errors"].items():
            rows.append(
                dict(
                    case=case,
                    probe=probe,
                    fitted="yes" if e["fitted"] else "check",
                    rms_before=e["rms_before"],
                    rms_after=e["rms_after"],
                    rel_before=e["rms_before_over_std"],
                    rel_after=e["rms_after_over_std"],
                    start=start,
                    fitted_values=fitted,
                    loss=f"{s['loss_start']:.4g} -> {s['loss_best']:.4g}",
                    iterations=s["iterations"],
                    minutes=s["seconds"] / 60,
                )
            )
    write_table("calibration_real", rows)


if __name__ == "__main__":
    main()
