"""The step of an earlier commit against the working tree's, compiled in one process, paired.

    python -m experiments.benchmarks.commit_ab REV [--size 7k] [--method sun] [--rounds 100]
        [--steps 10] [--from-time T] [--tag NAME]

`git archive REV jaxmps` is unpacked into a temporary directory as the package
`jaxmps_REV` (its imports renamed), so both versions of the solver live in one process. Each
builds the benchmark's dam break (`bench.A / bench.SIZES[size]`), runs 20 steps, and compiles
one `--steps`-step `run_steps` chunk from there (with `--from-time T`: both from the state
at t = T of one host-driver run of the working tree's solver, with the capacities it grew,
to time a developed flow); every round then times both chunks back to
back, in alternating order. The per-round ratio is what the table reports (median and
quartiles, for the wall and the process CPU time), with the largest position difference after
a chunk (in l0) and the CG iterations of each.

Why: single-change A/Bs of a few per cent are at the noise of this machine, and keeping the
changes that happened to measure well overstates them (five changes each kept at
0.93-0.99x gave 0.96-0.99x together against their base commit in four runs of this script,
and a null A/B of identical code read 1.012x). This measures what a series of commits bought.

Writes results/commit_ab_<REV>[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time

import jax
import numpy as np

from experiments.benchmarks import write_table
from experiments.benchmarks.common import CAPACITIES, SIZES, A, developed, make_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def unpack(rev: str, into: str) -> str:
    """The package at `rev` as `jaxmps_<rev>` under `into`; returns the package name."""
    name = "jaxmps_" + re.sub(r"\W", "_", rev)
    archive = os.path.join(into, "src.tar")
    subprocess.run(
        ["git", "-C", ROOT, "archive", "-o", archive, rev, "jaxmps"], check=True, text=True
    )
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    os.rename(os.path.join(into, "jaxmps"), os.path.join(into, name))
    for folder, _, files in os.walk(os.path.join(into, name)):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(folder, f)
                with open(path) as fh:
                    text = fh.read()
                text = re.sub(r"\b(from|import) jaxmps\b", rf"\1 {name}", text)
                text = text.replace('"jaxmps.', f'"{name}.')
                with open(path, "w") as fh:
                    fh.write(text)
    return name


def chunk(package: str, size: str, method: str, steps: int, start=None):
    """(compiled chunk, params, its start state, its output) of `package`'s solver; `start`:
    a developed scene (bench.developed) whose state and capacities it starts from."""
    scenes = importlib.import_module(f"{package}.scenes")
    run_steps = importlib.import_module(f"{package}.rollout").run_steps
    s = scenes.dam_break(l0=A / SIZES[size], method=method)
    config = s.config
    if start is None:
        state, _ = run_steps(config, s.params, s.state, 20)
    else:
        fields = ("position", "velocity", "pressure", "time", "step")
        state = s.state.replace(**{f: getattr(start.state, f) for f in fields})
        config = config.replace(**{k: start.config.setting(k) for k in CAPACITIES})
    compiled = run_steps.lower(config, s.params, state, steps).compile()
    out = jax.block_until_ready(compiled(s.params, state))
    return compiled, s.params, state, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("rev")
    ap.add_argument("--size", default="7k")
    ap.add_argument("--method", default="sun")
    ap.add_argument("--rounds", type=int, default=100)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--from-time", type=float, default=None)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        old = unpack(args.rev, tmp)
        sys.path.insert(0, tmp)
        start = None
        if args.from_time is not None:
            start, _ = developed(make_scene(args.size, args.method), args.from_time)
        chunks = [chunk(p, args.size, args.method, args.steps, start) for p in (old, "jaxmps")]
        wall = np.zeros((args.rounds, 2))
        cpu = np.zeros((args.rounds, 2))
        for r in range(args.rounds):
            for k in (0, 1) if r % 2 == 0 else (1, 0):
                compiled, params, state, _ = chunks[k]
                t0, c0 = time.perf_counter(), time.process_time()
                jax.block_until_ready(compiled(params, state))
                wall[r, k] = 1e3 * (time.perf_counter() - t0) / args.steps
                cpu[r, k] = 1e3 * (time.process_time() - c0) / args.steps
    l0 = A / SIZES[args.size]
    positions = [np.asarray(c[3][0].position) for c in chunks]
    ratio, cpu_ratio = wall[:, 1] / wall[:, 0], cpu[:, 1] / cpu[:, 0]
    row = dict(
        rev=args.rev,
        size=args.size,
        method=args.method,
        rounds=args.rounds,
        steps=args.steps,
        from_time=args.from_time,
        ms_rev=float(np.median(wall[:, 0])),
        ms_tree=float(np.median(wall[:, 1])),
        ratio=float(np.median(ratio)),
        ratio_q25=float(np.percentile(ratio, 25)),
        ratio_q75=float(np.percentile(ratio, 75)),
        cpu_ratio=float(np.median(cpu_ratio)),
        cg_rev=float(np.mean(np.asarray(chunks[0][3][1].cg_iterations))),
        cg_tree=float(np.mean(np.asarray(chunks[1][3][1].cg_iterations))),
        max_dx_l0=float(np.max(np.abs(positions[1] - positions[0]))) / l0,
    )
    name = "commit_ab_" + re.sub(r"\W", "_", args.rev) + (f"_{args.tag}" if args.tag else "")
    write_table(name, [row])


if __name__ == "__main__":
    main()
