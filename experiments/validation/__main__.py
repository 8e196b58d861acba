"""Regenerate the validation tables and figures, case by case, then the tables in the docs.

    python -m experiments.validation [--quick] [--only NAME ...] [--results DIR]

The full form runs each case with the arguments its section of docs/validation.md names
(hours on a 2-core machine) into experiments/validation/results/ and refreshes the tables in
README.md and docs/ (`experiments.update_docs`). `--quick` runs every case at its coarsest
resolution and for a short time (minutes) into a scratch folder (`--results`, default
experiments/validation/results/quick/): a check that every script still runs and writes its
table, which the test suite does (tests/test_validation_suite.py). A case that fails is
named at the end and the exit status is 1.
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
import time

from experiments import update_docs

# name: (module, full arguments, quick arguments or None: full form only, its checks are
# in the test suite or its geometry has no coarse form)
CASES = {
    "hydrostatic": (
        "hydrostatic",
        "--method sun --gammas none --resolutions 20 40 --t-end 3 --save-every 0 2.5 10 "
        "--variants '{\"settle\": 0}'",
        "--method sun --gammas none --resolutions 10 --t-end 0.3 --save-every 5",
    ),
    "tank_every_step": (
        "tank_every_step",
        "--resolutions 20 40 60 --t-end 10",
        "--resolutions 10 --t-end 0.2",
    ),
    "dam_break_front": (
        "dam_break_front",
        "--gammas 0.1",
        "--resolutions 10 --gammas 0.1 --t-end 0.1",
    ),
    # the Lobovský and Zhou tanks admit no spacing coarser than 0.01 / 0.02 m: full form only
    "dam_break_pressure": ("dam_break_pressure", "", None),
    "sloshing_free": (
        "sloshing_free",
        "",
        "--depths 0.2 --resolutions 20 --periods 1",
    ),
    "sloshing_forced": ("sloshing_forced", "", "--case faltinsen --t-end 0.5"),
    "stability": ("stability", "", None),
    "gradient_check": ("gradient_check", "--scene sloshing", None),
}


def run_case(module: str, arguments: str, results: str | None) -> tuple[bool, float]:
    """Run one validation script as `python -m`; (succeeded, seconds)."""
    env = dict(os.environ)
    if results:
        env["EXPERIMENTS_RESULTS"] = results
    command = [sys.executable, "-m", f"experiments.validation.{module}", *shlex.split(arguments)]
    print("$", " ".join(command[1:]), flush=True)
    t0 = time.perf_counter()
    done = subprocess.run(command, env=env)
    return done.returncode == 0, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse and short, into --results")
    ap.add_argument("--only", nargs="+", choices=list(CASES), default=list(CASES))
    ap.add_argument("--results", default=None, help="folder for the tables (quick default: "
                    "experiments/validation/results/quick)")  # fmt: skip
    args = ap.parse_args()
    results = args.results
    if args.quick and results is None:
        results = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "quick")
    failed = []
    for name in args.only:
        module, full, quick = CASES[name]
        if args.quick and quick is None:
            print(f"{name}: full form only", flush=True)
            continue
        ok, seconds = run_case(module, quick if args.quick else full, results)
        print(f"{name}: {'done' if ok else 'FAILED'} in {seconds:.0f} s", flush=True)
        if not ok:
            failed.append(name)
    if not args.quick and results is None:
        update_docs.main()
    if failed:
        sys.exit(f"failed: {', '.join(failed)}")


if __name__ == "__main__":
    main()
