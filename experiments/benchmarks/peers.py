"""The peer codes of the benchmark: the NumPy/SciPy classic MPS reference
(`bench_reference.ClassicMPS`) and PySPH's own dam_break_2d example, run as a subprocess."""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import time

import numpy as np

from experiments.benchmarks.common import make_scene
from jaxmps.driver.rollout import run_steps

DEFAULT_PYSPH = "/work/pysph-venv/bin/python"


def reference_model(size: str):
    """(config, bench_reference.ClassicMPS) of the classic dam break of `size`, started from
    the jaxmps state after 10 steps (where it was validated against jaxmps classic), warmed up
    by one step."""
    from experiments.benchmarks.bench_reference import ClassicMPS

    scene = make_scene(size, "classic")
    c = scene.config
    start, _ = run_steps(c, scene.params, scene.state, 10)
    ref = ClassicMPS(
        np.asarray(start.position),
        np.asarray(scene.kinds),
        c.l0,
        float(scene.params.dt),
        pressure=np.asarray(start.pressure),
    )
    ref.u = np.asarray(start.velocity).copy()
    ref.step()  # warm-up
    return c, ref


def bench_reference(size: str, steps: int, jax_rows: list[dict]) -> dict:
    c, ref = reference_model(size)
    ts, iters = [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        ref.step()
        ts.append(time.perf_counter() - t0)
        iters.append(ref.cg_iterations)
    ms = 1e3 * statistics.median(ts)
    row = dict(
        size=size,
        code="numpy/scipy classic",
        fluid=c.n_fluid,
        particles=c.n_total,
        ms_per_step=ms,
        ps_per_s=c.n_fluid / (ms * 1e-3),
        cg_iter_mean=np.mean(iters),
    )
    row["cg_iter_mean"] = float(row["cg_iter_mean"])
    for r in jax_rows:
        if r["size"] == size:
            suffix = "" if r["variant"] == "default" else f"_{r['variant']}"
            row[f"ratio_jaxmps_{r['method']}{suffix}"] = r["ps_per_s"] / row["ps_per_s"]
    return row


# ---------------------------------------------------------------- PySPH


PYSPH_DRIVER = """
import sys
sys.argv = ["dam_break_2d"] + sys.argv[1:]
from pysph.examples.dam_break_2d import DamBreak2D
app = DamBreak2D()
app.run()
print("BENCH_RESULT t_end=%r steps=%r" % (float(app.solver.t), int(app.solver.count)))
"""


def bench_pysph(python: str, dx: float | None, max_steps: int) -> dict:
    """PySPH's own dam_break_2d example (IISPH, serial) through a three-line driver that runs
    it as `python -m pysph.examples.dam_break_2d` would and prints the simulated time and step
    count at the end (its time step is adaptive); particle counts and `Run took` from its log."""
    args = ["--scheme", "iisph", "--max-steps", str(max_steps), "--disable-output",
            "--no-openmp"]  # fmt: skip
    if dx:
        args += ["--dx", str(dx)]
    args += ["-d", os.path.join("/tmp", f"pysph_bench_{os.getpid()}_{dx}")]
    t0 = time.perf_counter()
    proc = subprocess.run([python, "-c", PYSPH_DRIVER, *args], capture_output=True, text=True,
                          cwd="/tmp")  # fmt: skip
    wall = time.perf_counter() - t0
    text = proc.stdout + proc.stderr
    if proc.returncode:
        raise RuntimeError(f"PySPH failed ({proc.returncode}): {text[-2000:]}")
    return parse_pysph(text, wall, dx, " ".join(args))


def parse_pysph(log: str, wall: float, dx, args: str) -> dict:
    def last(pattern, cast=float):
        m = re.findall(pattern, log)
        return cast(m[-1]) if m else None

    return dict(
        code="PySPH 1.0b2 IISPH (serial)",
        dx=dx if dx else 0.03,
        fluid=last(r"fluid:\s*(\d+)", int),
        particles=last(r"Total:\s*(\d+)", int),
        steps=last(r"steps=(\d+)", int),
        t_end=last(r"t_end=([\d.eE+-]+)"),
        setup_s=last(r"Setup took:\s*([\d.eE+-]+)"),
        run_s=last(r"Run took:\s*([\d.eE+-]+)"),
        wall_s=wall,
        args=args,
    )
