"""A/B timing of the dam-break step across code versions, alternating, in separate processes.

    python -m experiments.benchmarks.step_ab REV [REV ...] [--size 5k] [--method sun] [--rounds 3]
        [--repeats 5] [--steps 20] [--set key=value ...] [--tag NAME]

Each REV is a git revision of this repository (checked out with `git worktree add` under a
temporary directory) or the path of a source tree (`.` for the working tree). Every round runs
each version once, one after the other, each in a fresh Python process that compiles
`run_steps` for `--steps` steps of `bench.make_scene(size, method, **set)`, runs one warm-up
chunk and then times `--repeats` chunks from its end state (median per step, as `bench.py`).
A version may carry its own scene options after '+': `.+skin=0.3+mg_sweeps=2`. `--start
FILE.npz` starts every version from a saved state (arrays named as the State fields, e.g.
written by `--save-start T`, which runs the working tree's scene to time T and saves it), with
the capacities sized again at its positions (`capacities.size`), to time a phase
of the flow other than its start. Alternating versions in every round is what makes a
comparison possible on a machine whose speed drifts by 2x within minutes; compare
the versions within a round.

Prints and writes results/step_ab[_TAG].{md,csv}: one row per round and version with ms per
step, its minimum, CG iterations per step, process CPU time / wall time, and the ratio to the
first version in the same round.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import subprocess
import sys
import tempfile

from experiments.benchmarks import write_table

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))

CHILD = """
import json, statistics, sys, time
tree, size, method, steps, repeats, overrides, start = sys.argv[1:8]
sys.path[:0] = [tree, tree + "/experiments"]
import dataclasses, jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
try:
    from experiments.benchmarks.common import make_scene
except ImportError:  # a revision from before experiments/benchmarks/
    from bench import make_scene
from jaxmps.driver.rollout import run_steps
scene = make_scene(size, method, **json.loads(overrides))
if start:
    try:
        from jaxmps.driver.capacities import size as size_capacities
    except ImportError:  # a revision from before jaxmps.driver.capacities
        from jaxmps.scenes._build import size_capacities
    saved = np.load(start)
    state = scene.state.replace(**{k: jnp.asarray(saved[k], getattr(scene.state, k).dtype)
                                   for k in saved.files})
    scene = dataclasses.replace(scene, state=state,
                                config=size_capacities(scene.config, saved["position"]))
steps, repeats = int(steps), int(repeats)
f = run_steps.lower(scene.config, scene.params, scene.state, steps).compile()
start, _ = jax.block_until_ready(f(scene.params, scene.state))
ts, cpu = [], []
for _ in range(repeats):
    c0, t0 = time.process_time(), time.perf_counter()
    _, d = jax.block_until_ready(f(scene.params, start))
    ts.append(time.perf_counter() - t0)
    cpu.append((time.process_time() - c0) / ts[-1])
print("RESULT " + json.dumps(dict(
    ms_per_step=1e3 * statistics.median(ts) / steps, min_ms=1e3 * min(ts) / steps,
    cg=float(np.mean(d.cg_iterations)), cpu_per_wall=statistics.median(cpu),
    flags=int(np.bitwise_or.reduce(np.asarray(d.flags))))))
"""


def source_tree(rev: str, scratch: str) -> str:
    """A directory holding version `rev`: a path as given, else a detached git worktree."""
    if os.path.isdir(rev):
        return os.path.abspath(rev)
    path = os.path.join(scratch, rev.replace("/", "_"))
    subprocess.run(
        ["git", "-C", ROOT, "worktree", "add", "--detach", "-f", path, rev],
        check=True,
        capture_output=True,
    )
    return path


def parse_options(items: list[str]) -> dict:
    """key=python-literal pairs -> dict."""
    return {k: ast.literal_eval(v) for k, v in (kv.split("=", 1) for kv in items)}


def save_start(size: str, method: str, overrides: dict, t: float, path: str) -> None:
    """The working tree's scene run to time t (the simulate driver), saved as State arrays."""
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    from experiments.benchmarks.common import make_scene
    from jaxmps.driver.simulate import simulate

    result = simulate(make_scene(size, method, **overrides), t, progress=False)
    last = dict(position=result.positions[-1], velocity=result.velocities[-1],
                pressure=result.pressures[-1], time=result.times[-1])  # fmt: skip
    np.savez(path, **last)
    print(f"saved the state at t = {float(result.times[-1]):.4g} s to {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("revs", nargs="+")
    ap.add_argument("--size", default="5k")
    ap.add_argument("--method", default="sun")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--set", nargs="*", default=[], help="scene options, key=python-literal")
    ap.add_argument("--tag", default="")
    ap.add_argument("--start", default="", help="a saved state (.npz) to start from")
    ap.add_argument("--save-start", type=float, default=None, metavar="T",
                    help="run the scene to time T, save it to --start, exit")  # fmt: skip
    args = ap.parse_args()
    common = parse_options(args.set)
    if args.save_start is not None:
        save_start(args.size, args.method, common, args.save_start, args.start)
        return
    rows = []
    with tempfile.TemporaryDirectory(prefix="step_ab_") as scratch:
        trees = {rev: source_tree(rev.split("+")[0], scratch) for rev in args.revs}
        try:
            for k in range(args.rounds):
                first = None
                for rev, tree in trees.items():
                    overrides = {**common, **parse_options(rev.split("+")[1:])}
                    cmd = [sys.executable, "-c", CHILD, tree, args.size, args.method,
                           str(args.steps), str(args.repeats), json.dumps(overrides),
                           os.path.abspath(args.start) if args.start else ""]  # fmt: skip
                    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tree)
                    lines = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
                    if proc.returncode or not lines:
                        raise RuntimeError(f"{rev} failed:\n{proc.stderr[-2000:]}")
                    row = dict(round=k, version=rev, **json.loads(lines[-1][7:]))
                    first = first or row["ms_per_step"]
                    row["ratio_to_first"] = row["ms_per_step"] / first
                    print(row, flush=True)
                    rows.append(row)
        finally:
            for tree in trees.values():
                if tree.startswith(scratch):
                    subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", tree],
                                   capture_output=True)  # fmt: skip
    write_table(f"step_ab{'_' + args.tag if args.tag else ''}", rows)


if __name__ == "__main__":
    main()
