"""Where the compiled step spends its time, by source line (XLA:CPU profiler).

    python -m experiments.benchmarks.profile_step [--size 5k] [--method sun] [--steps 10] [--top 30]
        [--config '{"mg_cell": 4.0}'] [--by line|scope] [--tag NAME]

Compiles the benchmark's dam break (`bench.make_scene`) as one `run_steps` chunk, warms it up,
runs it once under `jax.profiler.trace(create_perfetto_trace=True)`, and attributes every
executed thunk (fusion, gather, scatter, ...) to the jaxmps source line it came from, through
the stack-frame tables (FileNames / FileLocations / StackFrames, `stack_frame_id=`) of the
optimised HLO. Prints and writes `results/profile_step_<size>_<method>[_TAG].{md,csv}`: ms per step
per source line (innermost jaxmps frame and its caller; `--by scope`: per stage of the step,
its `jax.named_scope`), thunk count per step, share.

Read it as a ranking, not a measurement: the profiler adds a cost to each of the ~1,000 thunks
of a step (5k sun: 59-63 ms per step attributed against 53-63 ms unprofiled on this machine),
and a line's cost inside the step can differ from the same code timed alone. Acting on it can
give nothing: on an experimental build it put ~23 ms per step in the multigrid build, and
rewriting those lines made the step no faster. It can mislead outright: one variadic
reduction in place of each YNNPACK row sum cut the profiled 7k step from 37.8 to 29.4 ms,
while the step itself, paired, took 1.04x the wall time and 1.06x the CPU time. Confirm any
lead by timing the step itself (bench.py --variants, or alternating builds).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import glob
import gzip
import json
import os
import re
import tempfile

import jax

from experiments.benchmarks import write_table
from experiments.benchmarks.common import make_scene
from jaxmps.driver.rollout import run_steps  # noqa: E402

_SECTIONS = ("FileNames", "FunctionNames", "FileLocations", "StackFrames")


def source_lines(hlo: str) -> dict[str, str]:
    """Instruction name -> 'file:line (function) < caller' from the HLO's stack-frame tables."""
    tables = {name: {} for name in _SECTIONS}
    section = None
    for line in hlo.splitlines():
        if line.strip() in _SECTIONS:
            section = line.strip()
            continue
        m = re.match(r"(\d+) (.*)", line)
        if section and m:
            tables[section][int(m.group(1))] = m.group(2)
        elif line.strip():
            section = None
    files = {k: v.strip('"').split("/")[-1] for k, v in tables["FileNames"].items()}
    funcs = {k: v.strip('"') for k, v in tables["FunctionNames"].items()}
    where = {}
    for k, v in tables["FileLocations"].items():
        m = re.search(r"file_name_id=(\d+) function_name_id=(\d+) line=(\d+)", v)
        where[k] = f"{files[int(m.group(1))]}:{m.group(3)} ({funcs[int(m.group(2))]})"
    frames = {}
    for k, v in tables["StackFrames"].items():
        m = re.search(r"file_location_id=(\d+) parent_frame_id=(\d+)", v)
        frames[k] = (where[int(m.group(1))], int(m.group(2)))

    def chain(frame: int) -> str:
        out = []
        while frame in frames and len(out) < 2:
            loc, parent = frames[frame]
            out.append(loc)
            frame = parent if parent != frame else -1
        return " < ".join(out)

    names = {}
    for line in hlo.splitlines():
        m = re.match(r"\s*(?:ROOT )?%([\w.\-]+) = .*stack_frame_id=(\d+)", line)
        if m:
            names[m.group(1)] = chain(int(m.group(2)))
    return names


def scopes(hlo: str) -> dict[str, str]:
    """Instruction name -> the innermost named scope of the step it lies in (jax.named_scope
    in step.py: explicit, collision, star_pairs, source, neumann, assemble, solve,
    correction, shifting, search, ...; "(unscoped)" for the rest)."""
    names = {}
    for line in hlo.splitlines():
        m = re.match(r'\s*(?:ROOT )?%([\w.\-]+) = .*op_name="([^"]+)"', line)
        if m:
            parts = [p for p in m.group(2).split("/")[:-1] if re.fullmatch(r"[a-z_]+", p)]
            known = [p for p in parts if p not in ("while", "body", "cond", "closed_call")]
            names[m.group(1)] = known[-1] if known else "(unscoped)"
    return names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", default="5k")
    ap.add_argument("--method", default="sun")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--config", default="{}", help="JSON dict of Config fields to replace")
    ap.add_argument("--tag", default="", help="suffix of the result files")
    ap.add_argument(
        "--by",
        choices=("line", "scope"),
        default="line",
        help="attribute to source lines or to the step's named scopes",
    )
    args = ap.parse_args()

    scene = make_scene(args.size, args.method)
    scene = dataclasses.replace(scene, config=scene.config.replace(**json.loads(args.config)))
    config, params, state = scene.config, scene.params, scene.state
    compiled = run_steps.lower(config, params, state, args.steps).compile()
    state, _ = jax.block_until_ready(compiled(params, state))
    jax.block_until_ready(compiled(params, state))
    with tempfile.TemporaryDirectory() as trace_dir:
        with jax.profiler.trace(trace_dir, create_perfetto_trace=True):
            jax.block_until_ready(compiled(params, state))
        (path,) = glob.glob(os.path.join(trace_dir, "**", "*.trace.json.gz"), recursive=True)
        with gzip.open(path) as f:
            events = json.load(f)["traceEvents"]

    hlo = compiled.as_text()
    where = scopes(hlo) if args.by == "scope" else source_lines(hlo)
    total, count = collections.Counter(), collections.Counter()
    for e in events:  # while loops contain their body's thunks: count the thunks only
        name = e.get("name", "")
        if e.get("ph") == "X" and name in where and not name.startswith("while"):
            total[where[name]] += e.get("dur", 0.0)
            count[where[name]] += 1
    attributed = sum(total.values())
    rows = [
        dict(
            source=src,
            ms_per_step=us / 1e3 / args.steps,
            thunks_per_step=count[src] / args.steps,
            share=us / attributed,
        )
        for src, us in total.most_common(args.top)
    ]
    print(f"attributed: {attributed / 1e3 / args.steps:.1f} ms per step (profiled)")
    tag = f"_{args.tag}" if args.tag else ""
    write_table(f"profile_step_{args.size}_{args.method}{tag}", rows)


if __name__ == "__main__":
    main()
