"""The floors of a tank at rest (0.4 m x h = 0.2 m) with a frame at every step, streamed.

    python -m experiments.validation.tank_every_step [--resolutions 20 40 60] [--t-end 10]
        [--method enhanced] [--set settle=0 ...] [--tag NAME]

A frame at every step of a long run at h/60 would hold tens of gigabytes; this script keeps,
for every step, only what the floors ask: the RMS and the mean of (p - rho g (h - y)) / (rho
g h) over the interior particles (deeper than 3 l0 below the surface at the start, as
`validation.hydrostatic_errors`), the bottom row's mean pressure against rho g (h - y) there,
and the fastest fluid particle. The steps are those of `jaxmps.simulate` with the scene's
fixed dt (the same `step.advance_carried`, the carry handed from chunk to chunk), and a run's
trajectory does not depend on its output interval (tests/test_output_independence.py), so the
statistics of `save_every` = 5 and 20 are those of every 5th and 20th step here.

Reports for each resolution and interval the worst frame (after the start) and its time, the
frames above 0.1 rho g h, the bottom-pressure error and the fastest particle / sqrt(g h), the
last two over the second half. Writes experiments/validation/results/tank_every_step[_TAG].md.
"""

from __future__ import annotations

import argparse
import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments.validation import scene_options, write_table
from jaxmps import scenes
from jaxmps.core import step
from jaxmps.core.flags import CAPACITY, FATAL, describe

INTERVALS = (1, 5, 20)
CHUNK = 500


@functools.partial(jax.jit, static_argnums=(0, 5))
def _chunk(config, params, state, carry, masks, n):
    """n steps from (state, carry) and, for each, (rms, mean offset, bottom p, bottom ref,
    u_max, flags)."""
    interior, bottom, rho_g, h = masks
    nf = config.n_fluid

    def body(both, _):
        s, c, diag = step.advance_carried(config, params, *both)
        y, p = s.position[:nf, 1], s.pressure[:nf]
        ref = rho_g * (h - y)
        dev = jnp.where(interior, (p - ref) / (rho_g * h), 0.0)
        count = jnp.sum(interior)
        rms = jnp.sqrt(jnp.sum(dev**2) / count)
        mean = jnp.sum(dev) / count
        speed = jnp.sqrt(jnp.max(jnp.sum(s.velocity[:nf] ** 2, axis=1)))
        stats = (
            rms,
            mean,
            jnp.sum(jnp.where(bottom, p, 0.0)),
            jnp.sum(jnp.where(bottom, ref, 0.0)),
            speed,
            diag.flags,
        )
        return (s, c), stats

    (state, carry), stats = jax.lax.scan(body, (state, carry), None, length=n)
    return state, carry, stats


def run(scene, t_end: float) -> dict:
    """Per-step statistics of `scene` over t_end (numpy arrays: time, rms, mean, bottom_p,
    bottom_ref, u_max)."""
    config, params, state = scene.config, scene.params, scene.state
    nf, l0 = config.n_fluid, config.l0
    g, rho, h = -float(params.gravity[1]), float(params.rho), scene.meta["depth"]
    y0 = np.asarray(state.position[:nf, 1])
    masks = (jnp.asarray(y0 < h - 3 * l0), jnp.asarray(y0 < l0), rho * g, h)
    dt = float(params.dt)
    steps = round(t_end / dt)
    carry = step.first_carry(config, params, state)
    parts = []
    for start in range(0, steps, CHUNK):
        n = min(CHUNK, steps - start)
        state, carry, stats = _chunk(config, params, state, carry, masks, n)
        stats = [np.asarray(v) for v in stats]
        flags = int(np.bitwise_or.reduce(stats[-1]))
        if flags & (FATAL | CAPACITY):
            raise SystemExit(f"step {start}..{start + n}: {'; '.join(describe(flags))}")
        parts.append(stats[:-1])
    names = ("rms", "mean", "bottom_p", "bottom_ref", "u_max")
    out = {k: np.concatenate([p[i] for p in parts]) for i, k in enumerate(names)}
    out["time"] = dt * np.arange(1, steps + 1)
    out["sqrt_gh"] = math.sqrt(g * h)
    return out


def floors(stats: dict, every: int) -> dict:
    """The floors' measures over the frames every `every` steps (simulate's save_every)."""
    pick = slice(every - 1, None, every)
    t, rms = stats["time"][pick], stats["rms"][pick]
    late = t >= 0.5 * stats["time"][-1]
    worst = int(np.argmax(rms))
    bottom = stats["bottom_p"][pick][late].sum() / stats["bottom_ref"][pick][late].sum() - 1
    return dict(
        save_every=every,
        frames=len(t),
        worst_frame_rms=float(rms[worst]),
        worst_frame_t=float(t[worst]),
        worst_frame_offset=float(stats["mean"][pick][worst]),
        frames_above_0_1=int((rms > 0.1).sum()),
        first_frame_rms=float(rms[0]),
        late_noise_rms=float(np.sqrt(np.mean(rms[late] ** 2))),
        bottom_p_error=float(bottom),
        late_max_u_over_sqrt_gh=float(stats["u_max"][pick][late].max() / stats["sqrt_gh"]),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolutions", type=int, nargs="+", default=[20, 40, 60])
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--method", default="enhanced", choices=("classic", "sun", "enhanced"))
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    options, depth, rows = scene_options(args.set), 0.2, []
    for n in args.resolutions:
        t0 = time.perf_counter()
        scene = scenes.hydrostatic(0.4, depth, depth / n, method=args.method, **options)
        stats = run(scene, args.t_end)
        seconds = time.perf_counter() - t0
        for every in INTERVALS:
            rows.append(
                dict(l0=f"h/{n}", method=args.method, **floors(stats, every), run_s=seconds)
            )
            print(rows[-1], flush=True)
    write_table("tank_every_step" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
