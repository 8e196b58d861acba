"""Performance benchmark: the 2D dam break at ~1k / 5k / 7k / 20k / 80k fluid particles, with
a NumPy/SciPy classic MPS reference and PySPH (IISPH) measured in the same run.

    python -m experiments.benchmarks.bench [--sizes 1k 5k 20k] [--methods sun classic] [--steps 20]
        [--repeats 3] [--grad-sizes 1k] [--grad-steps 200] [--reference-sizes 1k 5k]
        [--pysph /work/pysph-venv/bin/python] [--pysph-dx 0.0145] [--tag NAME]

Scene: `jaxmps.scenes.dam_break(l0=a/n)`, a = 0.146 m column a x 2a in a 4a x 4a tank, so the
fluid count is 2 n^2: 1k -> n = 22 (968), 5k -> 50 (5,000), 7k -> 59 (6,962), 20k -> 100
(20,000), 80k -> 200 (80,000; slow on this machine, only on request). Particle-steps/s are
counted with the FLUID particles (`ps_per_s`) and with all particles (`ps_per_s_all`, walls and
dummies included); PySPH's count is all its particles (fluid + solid).

Forward rows (per size and method), all in one process:
- compile_s: `jaxmps.driver.rollout.run_steps.lower(config, params, state, steps).compile()`;
- warm-up: one chunk of `steps` steps from the scene's initial state (its final state is the
  starting state of every timed repeat, so each repeat does the same work); ms_per_step: the
  median over `repeats` chunks / steps; flags must be 0 (else capacities are grown and retried);
- the split, by jitting the pieces separately on the state the timed chunks start from:
  * search_ms: `jax.jit(neighbors.build)` on its positions, times the mean number of searches
    per step (Diagnostics.rebuilt: the rollout carries the table and searches only when some
    particle has moved more than skin/2 since it was built);
  * ppe: the PPE system of that state is captured by running `step.step` once with
    `pressure.solve` wrapped (the wrapper returns the system it was given), then
    `jax.jit(pressure.solve)` is timed on it: ms_per_cg_iter = that time / its iterations;
    ppe_ms = ms_per_cg_iter x the chunk's mean CG iterations per step (cg_iter_mean, from the
    Diagnostics of the timed chunk); matvec_ms: one `pressure.apply`, timed as 50 applications
    in a `fori_loop`;
  * rest_ms = ms_per_step - search_ms - ppe_ms (explicit part, pair geometry, number density,
    sources, assembly, collision, gradient, shifting, diagnostics, scan overhead);
  ppe_frac, search_frac: shares of the step;
- memory: the compiled chunk's memory_analysis() (temp + argument bytes, MB) and the process
  max RSS (resource.getrusage, MB; monotone over the run, so read in increasing size order).
- roofline: bytes per CG iteration, estimated as the matvec's streams — index int32 (4 B),
  weight float64 (8 B) and the gathered x_j float64 (8 B) for each of the n_active x K entries
  of the PPE rows (the `K` column: the packed Config.ppe_columns, 35 at 5k,
  not the neighbour table's 49), plus ~12 float64 vector passes per iteration (x, diagonal,
  Dirichlet mask and result of the matvec; x, r, d, z updates; two dot products) — divided by
  the measured bandwidth (NumPy streaming copy, `np.copyto` of 128 MB float64 arrays, 16 B
  per element, and of an array of the matvec's own working-set size, which stays in cache:
  `bw_cache`). roof_ms_dram and roof_ms_cache are those times; ppe_vs_roof = ms_per_cg_iter /
  roof_ms_cache.

Gradient rows (`--grad-sizes`, default 1k; sun and classic): loss = mean final fluid pressure /
(rho g 2a) + mean final fluid x / a after `--grad-steps` (200) steps, differentiated w.r.t. all
of Params (one reverse pass); forward, value+grad and value+grad with checkpoint 20
(`jaxmps.driver.rollout`), median of 3 after warm-up, compile separate; temp+argument MB from
memory_analysis(); ratios to the forward run.

Reference rows: `bench_reference.ClassicMPS` (NumPy/SciPy, classic MPS written from the
equations, no collision safeguard), median per step at the sizes of `--reference-sizes`,
started from the scene's state after 10 steps (validated there against jaxmps classic to
~1e-12); ratio = jaxmps particle-steps/s / reference's for the same size.

PySPH row: only with `--pysph PYTHON` (a Python with pysph 1.0b2; default
/work/pysph-venv/bin/python when it exists), run as a subprocess doing what
    PYTHON -m pysph.examples.dam_break_2d --scheme iisph --max-steps 200 --disable-output
        --no-openmp [--dx DX]
does (a short driver, PYSPH_DRIVER, that also prints the simulated time at the end: IISPH's
step is adaptive). Its geometry is the same dam break with a = 1 m: dx = 0.03 (its default)
gives 2,278 fluid / 3,938 particles, dx = 0.02 about 5,000 fluid (the 5k row), dx = 1/22 the 1k
row. Ratios (jaxmps / PySPH) use the sun row of the nearest fluid count: per fluid
particle-step, per particle-step with all particles, and per unit of non-dimensional time
T = t sqrt(g / 2a) (s_per_T; cost to simulate the same physical event at that resolution).
PySPH is not a pip-installable extra here (it needs Cython at build time and
--no-build-isolation); install it in its own venv:
    python -m venv /work/pysph-venv
    /work/pysph-venv/bin/pip install numpy cython mako cyarray compyle pytools beaker \\
        setuptools wheel h5py
    /work/pysph-venv/bin/pip install --no-build-isolation pysph==1.0b2
Its log gives the particle count, the steps run, the final time and the wall time; the row
reports particle-steps/s (all its particles) and the cost per simulated second; the jaxmps
rows report the same (s_per_sim_s = ms_per_step / dt).

Writes experiments/benchmarks/results/bench[_TAG]_{forward,grad,reference,peers}.{md,csv} and
bench[_TAG].json (all rows and the machine numbers).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxmps
import jaxmps.core.step
from experiments.benchmarks import RESULTS, write_table
from experiments.benchmarks.common import (
    SIZES,
    VARIANTS,
    A,
    bandwidth,
    capture_system,
    compiled_chunk,
    jit_solve,
    make_scene,
    median_time,
    mem_mb,
    repeated_matvecs,
    rss_mb,
    triad_bandwidth,
)
from experiments.benchmarks.peers import DEFAULT_PYSPH, bench_pysph, bench_reference
from jaxmps.core import neighbors
from jaxmps.core.flags import describe
from jaxmps.driver.rollout import run_checkpointed, run_steps


def bench_forward(
    size: str, method: str, steps: int, repeats: int, bw: dict, variant: str = "default"
) -> dict:
    scene = make_scene(size, method, **VARIANTS[variant])
    config, compiled, compile_s, state, flags = compiled_chunk(
        scene.config, scene.params, scene.state, steps, f"{size} {method}"
    )
    params = scene.params
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _, diag = jax.block_until_ready(compiled(params, state))
        ts.append(time.perf_counter() - t0)
    ms_step = 1e3 * statistics.median(ts) / steps
    cg_mean = float(np.mean(np.asarray(diag.cg_iterations)))
    rebuilt = float(np.mean(np.asarray(diag.rebuilt)))

    # pieces on the state the timed chunks start from
    build = jax.jit(neighbors.build, static_argnums=0)
    jax.block_until_ready(build(config, state.position))
    t_build = median_time(lambda: build(config, state.position), max(5, repeats))
    system, x0 = capture_system(config, params, state)
    _, info = jax.block_until_ready(jit_solve(config, system, x0))
    t_solve = median_time(lambda: jit_solve(config, system, x0), max(5, repeats))
    iters = max(1, int(info.iterations))
    n_mv = 50
    xv = jnp.ones_like(system.rhs)
    jax.block_until_ready(repeated_matvecs(system, xv, n_mv))
    t_mv = median_time(lambda: repeated_matvecs(system, xv, n_mv), max(5, repeats)) / n_mv

    ms_iter = 1e3 * t_solve / iters
    search_ms = 1e3 * t_build * rebuilt
    ppe_ms = ms_iter * cg_mean
    k, na = system.index.shape
    bytes_iter = na * k * (4 + 8 + 8) + 12 * 8 * na
    dt = float(params.dt)
    row = dict(
        size=size,
        method=method,
        variant=variant,
        fluid=config.n_fluid,
        particles=config.n_total,
        K=k,
        steps=steps,
        compile_s=compile_s,
        ms_per_step=ms_step,
        ps_per_s=config.n_fluid / (ms_step * 1e-3),
        ps_per_s_all=config.n_total / (ms_step * 1e-3),
        dt_ms=1e3 * dt,
        s_per_sim_s=ms_step * 1e-3 / dt,
        search_ms=search_ms,
        rebuilt_per_step=rebuilt,
        cg_iter_mean=cg_mean,
        ms_per_cg_iter=ms_iter,
        matvec_ms=1e3 * t_mv,
        ppe_ms=ppe_ms,
        rest_ms=ms_step - search_ms - ppe_ms,
        search_frac=search_ms / ms_step,
        ppe_frac=ppe_ms / ms_step,
        bytes_per_iter_MB=bytes_iter / 1e6,
        roof_ms_dram=1e3 * bytes_iter / bw["dram"],
        roof_ms_cache=1e3 * bytes_iter / bandwidth(bytes_iter),
        mem_MB=mem_mb(compiled),
        rss_MB=rss_mb(),
        flags=" / ".join(describe(flags)) or "ok",
    )
    row["ppe_vs_roof"] = row["ms_per_cg_iter"] / row["roof_ms_cache"]
    row["ns_per_particle_step"] = 1e6 * ms_step / config.n_fluid
    return row, (scene, state)


# ---------------------------------------------------------------- gradients


def bench_grad(
    size: str, method: str, steps: int, checkpoint: int, variant: str = "default"
) -> list[dict]:
    scene = make_scene(size, method, **VARIANTS[variant])
    c = scene.config
    rho_g_h = 1000.0 * 9.81 * 2 * A

    def loss(params, ck=None):
        if ck:
            final, _ = run_checkpointed(c, params, scene.state, steps, ck)
        else:
            final, _ = run_steps(c, params, scene.state, steps)
        nf = c.n_fluid
        return jnp.mean(final.pressure[:nf]) / rho_g_h + jnp.mean(final.position[:nf, 0]) / A

    rows = []
    for name, fn in (
        ("forward", jax.jit(loss)),
        ("value+grad", jax.jit(jax.value_and_grad(loss))),
        (
            f"value+grad, checkpoint {checkpoint}",
            jax.jit(jax.value_and_grad(lambda p: loss(p, checkpoint))),
        ),
    ):
        t0 = time.perf_counter()
        compiled = fn.lower(scene.params).compile()
        compile_s = time.perf_counter() - t0
        jax.block_until_ready(compiled(scene.params))
        seconds = median_time(lambda compiled=compiled: compiled(scene.params), 3)
        rows.append(
            dict(
                size=size,
                method=method,
                variant=variant,
                fluid=c.n_fluid,
                steps=steps,
                run=name,
                compile_s=compile_s,
                seconds=seconds,
                mem_MB=mem_mb(compiled),
            )
        )
        print(rows[-1], flush=True)
    for r in rows:
        r["time_ratio"] = r["seconds"] / rows[0]["seconds"]
        r["mem_ratio"] = r["mem_MB"] / rows[0]["mem_MB"]
    rows[-1]["rss_MB"] = rss_mb()
    return rows


# ---------------------------------------------------------------- main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", nargs="+", default=["1k", "5k", "20k"], choices=list(SIZES))
    ap.add_argument("--methods", nargs="+", default=["sun", "classic"])
    ap.add_argument("--steps", type=int, default=20, help="steps per timed chunk")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--grad-sizes", nargs="*", default=["1k"], choices=list(SIZES))
    ap.add_argument("--grad-steps", type=int, default=200)
    ap.add_argument("--reference-sizes", nargs="*", default=["1k", "5k"], choices=list(SIZES))
    ap.add_argument("--reference-steps", type=int, default=5)
    ap.add_argument(
        "--pysph",
        default=DEFAULT_PYSPH if os.path.exists(DEFAULT_PYSPH) else None,
        help="a Python with pysph 1.0b2 installed (default: %(default)s)",
    )
    ap.add_argument(
        "--pysph-dx",
        type=float,
        nargs="*",
        default=[None],
        help="PySPH --dx values (default: its own, ~3.9k particles)",
    )
    ap.add_argument("--pysph-steps", type=int, default=200)
    ap.add_argument(
        "--variants",
        nargs="+",
        default=["default"],
        choices=list(VARIANTS),
        help="Config variants timed side by side; speedup is against the first",
    )
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    tag = f"_{args.tag}" if args.tag else ""
    sizes = sorted(args.sizes, key=lambda s: SIZES[s])

    machine = dict(
        platform=platform.platform(),
        python=sys.version.split()[0],
        jax=jax.__version__,
        jax_backend=jax.default_backend(),
        jax_devices=str(jax.devices()),
        cpu_count=os.cpu_count(),
        jaxmps=jaxmps.__file__,
        dram_copy_GBps=bandwidth(2**27) / 1e9,
        triad_GBps=triad_bandwidth() / 1e9,
        loadavg=os.getloadavg(),
    )
    bw = dict(dram=machine["dram_copy_GBps"] * 1e9)
    print(machine, flush=True)

    forward = []
    for size in sizes:
        for method in args.methods:
            for variant in args.variants:
                row, _ = bench_forward(size, method, args.steps, args.repeats, bw, variant)
                row["s_per_T"] = row["s_per_sim_s"] * math.sqrt(2 * A / 9.81)
                base = next(
                    r for r in forward + [row] if r["size"] == size and r["method"] == method
                )
                row["speedup"] = base["ms_per_step"] / row["ms_per_step"]
                forward.append(row)
                print(row, flush=True)
    write_table(f"bench{tag}_forward", forward)
    summary_keys = (
        "size method variant fluid compile_s ms_per_step ps_per_s speedup cg_iter_mean "
        "ms_per_cg_iter search_ms rebuilt_per_step ppe_ms rest_ms ppe_frac ns_per_particle_step"
    ).split()
    write_table(f"bench{tag}_summary", [{k: r[k] for k in summary_keys} for r in forward])

    grad = []
    for size in args.grad_sizes:
        for method in args.methods:
            grad += bench_grad(size, method, args.grad_steps, 20, args.variants[0])
    if grad:
        write_table(f"bench{tag}_grad", grad)

    reference = []
    for size in args.reference_sizes:
        reference.append(bench_reference(size, args.reference_steps, forward))
        print(reference[-1], flush=True)
    if reference:
        write_table(f"bench{tag}_reference", reference)

    peers = []
    if args.pysph:
        for dx in args.pysph_dx:
            try:
                peers.append(bench_pysph(args.pysph, dx, args.pysph_steps))
            except (RuntimeError, OSError) as e:
                error = " ".join(str(e).replace("|", "/").split())  # one table cell
                peers.append(dict(code="PySPH 1.0b2 IISPH (serial)", dx=dx, error=error[:300]))
            print(peers[-1], flush=True)
    else:
        peers.append(dict(code="PySPH", error=f"not run: no --pysph and no {DEFAULT_PYSPH}"))
    for p in peers:
        if p.get("run_s") and p.get("particles") and p.get("steps"):
            p["ms_per_step"] = 1e3 * p["run_s"] / p["steps"]
            p["ps_per_s"] = p["fluid"] * p["steps"] / p["run_s"]
            p["ps_per_s_all"] = p["particles"] * p["steps"] / p["run_s"]
            if p.get("t_end") and p["t_end"] > 1e-3:  # a collapsed adaptive step: no time
                p["dt_ms"] = 1e3 * p["t_end"] / p["steps"]
                p["s_per_sim_s"] = p["run_s"] / p["t_end"]
                # the same geometry (column a x 2a, a = 1 m here): cost per unit of t sqrt(g/2a)
                p["s_per_T"] = p["s_per_sim_s"] * math.sqrt(2 * 1.0 / 9.81)
            first = [r for r in forward if r["variant"] == args.variants[0]]
            near = [r for r in first if r["method"] == "sun"] or first
            if near:  # the jaxmps row of the nearest fluid count
                r = min(near, key=lambda r: abs(math.log(r["fluid"] / p["fluid"])))
                p["vs_jaxmps"] = f"{r['size']} {r['method']}"
                p["jaxmps_ratio_ps"] = r["ps_per_s"] / p["ps_per_s"]
                p["jaxmps_ratio_ps_all"] = r["ps_per_s_all"] / p["ps_per_s_all"]
                p["jaxmps_ratio_per_T"] = p["s_per_T"] / r["s_per_T"] if "s_per_T" in p else ""
    write_table(f"bench{tag}_peers", [{k: v for k, v in p.items() if k != "args"} for p in peers])

    with open(os.path.join(RESULTS, f"bench{tag}.json"), "w") as f:
        json.dump(
            dict(
                machine=machine,
                forward=forward,
                grad=grad,
                reference=reference,
                peers=peers,
                args=vars(args),
            ),
            f,
            indent=1,
            default=str,
        )


if __name__ == "__main__":
    main()
