"""What the persistent compilation cache saves a run of the CLI (jaxmps/driver/compile_cache.py).

    python -m experiments.benchmarks.compile_cache [--scene dam-break] [--rounds 3] [--tag NAME]
        [-- extra jaxmps run arguments]

Each round runs `jaxmps run SCENE --json` three times, each in a fresh process as a user
would: with `--no-cache`, then with an empty cache directory (cold: compiles and writes),
then again with that directory (warm: loads). Prints and writes
results/compile_cache[_TAG].{md,csv}: per case the median over rounds of the compile seconds
the driver reports (trace, lower and compile, or load, of every chunk program), the run
seconds, the process wall time, the programs loaded from and written to the cache, and
whether the frames are bit-identical to the uncached run's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from experiments.benchmarks import write_table
from jaxmps.driver import io

CASES = ("no cache", "cold cache", "warm cache")


def run_once(scene: str, extra: list[str], out: str, cache: str | None) -> dict:
    args = [sys.executable, "-m", "jaxmps.app.cli", "run", scene, "--json", "--out", out, *extra]
    args += ["--no-cache"] if cache is None else ["--cache-dir", cache]
    t0 = time.perf_counter()
    done = subprocess.run(args, capture_output=True, text=True, check=True)
    process_s = time.perf_counter() - t0
    summary = json.loads(done.stdout)
    return dict(summary, process_s=process_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scene", default="dam-break")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--tag", default="")
    ap.add_argument("extra", nargs="*", help="more `jaxmps run` arguments (after --)")
    args = ap.parse_args()

    records = {case: [] for case in CASES}
    identical = {case: True for case in CASES}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            cache = os.path.join(tmp, f"cache{r}")
            reference = None
            for case, where in zip(CASES, (None, cache, cache), strict=True):
                out = os.path.join(tmp, f"run{r}_{case.split()[0]}")
                s = run_once(args.scene, args.extra, out, where)
                records[case].append(s)
                frames = io.load(os.path.join(out, "result.h5"))
                if reference is None:
                    reference = frames
                same = np.array_equal(frames.positions, reference.positions) and np.array_equal(
                    frames.pressures, reference.pressures
                )
                identical[case] &= bool(same)
                print(
                    f"round {r} {case}: compile {s['compile_time_s']:.2f} s, "
                    f"run {s['run_time_s']:.2f} s, process {s['process_s']:.2f} s",
                    flush=True,
                )
    base = np.median([s["process_s"] for s in records["no cache"]])
    rows = []
    for case in CASES:
        rs = records[case]
        cc = [s["compile_cache"] or {"hits": 0, "writes": 0} for s in rs]
        rows.append(
            dict(
                case=case,
                scene=args.scene,
                rounds=len(rs),
                compile_s=float(np.median([s["compile_time_s"] for s in rs])),
                run_s=float(np.median([s["run_time_s"] for s in rs])),
                process_s=float(np.median([s["process_s"] for s in rs])),
                process_vs_no_cache=float(np.median([s["process_s"] for s in rs]) / base),
                loaded=int(np.median([c["hits"] for c in cc])),
                written=int(np.median([c["writes"] for c in cc])),
                steps=rs[0]["steps"],
                identical_frames=identical[case],
            )
        )
    write_table("compile_cache" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
