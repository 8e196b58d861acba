"""What a scene saves by compiling only the physics it uses.

    python -m experiments.benchmarks.specialisation [--l0 0.01] [--steps 50]

Tank at rest (scenes.sloshing 0.4 x 0.2 m without motion, l0 = h/20), sun preset, in three
forms that compute the same flow: as the fixed tank it is (no motion terms, no probes), with a
motion of zero amplitude (Sway(0, ...): the motion terms compiled and evaluated, contributing
nothing), and with that motion plus five probes; also the classic preset (no Neumann
couplings, no shifting) on the same tank. Time per step = median of 5 chunks of --steps steps
after a warm-up; compile time separate; ratio to the fixed tank in the same process. Writes
experiments/benchmarks/results/specialisation.{md,csv}.
"""

from __future__ import annotations

import argparse
import time

import jax

from experiments.benchmarks import write_table
from jaxmps import scenes
from jaxmps.core.motion import Sway
from jaxmps.core.probes import LevelProbe, PressureProbe
from jaxmps.driver.rollout import run_steps


def time_scene(scene, steps: int) -> tuple[float, float, object]:
    t0 = time.perf_counter()
    compiled = run_steps.lower(scene.config, scene.params, scene.state, steps).compile()
    compile_s = time.perf_counter() - t0
    state, _ = jax.block_until_ready(compiled(scene.params, scene.state))
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        state, diag = jax.block_until_ready(compiled(scene.params, state))
        times.append(time.perf_counter() - t0)
    return compile_s, sorted(times)[2] / steps, state


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--l0", type=float, default=0.01)
    ap.add_argument("--steps", type=int, default=50)
    args = ap.parse_args()
    probes = [PressureProbe(f"p{k}", 0.1 * k, 0.0) for k in range(1, 4)]
    probes += [LevelProbe("eta_left", 0.0), LevelProbe("eta_right", 0.4)]
    cases = {
        "sun, fixed tank, no probes": dict(method="sun"),
        "sun + zero motion": dict(method="sun", motion=Sway(0.0, 6.0)),
        "sun + zero motion + 5 probes": dict(method="sun", motion=Sway(0.0, 6.0), probes=probes),
        "classic, fixed tank, no probes": dict(method="classic"),
    }
    rows = []
    for name, kw in cases.items():
        scene = scenes.sloshing(length=0.4, depth=0.2, l0=args.l0, **kw)
        compile_s, per_step, state = time_scene(scene, args.steps)
        rows.append(
            dict(
                case=name,
                particles=scene.config.n_total,
                compile_s=compile_s,
                ms_per_step=1e3 * per_step,
            )
        )
        print(rows[-1], flush=True)
    for r in rows:
        r["ratio_to_fixed"] = r["ms_per_step"] / rows[0]["ms_per_step"]
    write_table("specialisation", rows)


if __name__ == "__main__":
    main()
