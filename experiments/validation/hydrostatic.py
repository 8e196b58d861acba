"""A tank at rest (0.4 m x h = 0.2 m) against p = rho g (h - y).

    python -m experiments.validation.hydrostatic [--resolutions 10 20 40] [--gammas 0.2 1.0]
        [--t-end 2]
        [--method classic] [--save-every 5] [--variants '{}' '{"shifting": false}' ...]
        [--tag NAME]

Reports the time-averaged (second half) mean pressure error at the bottom fluid row, the RMS
pressure noise over interior particles relative to rho g h, the worst single frame (its RMS,
time and mean offset: a whole-field flip shows as an offset), the frames noisier than 0.1 rho g
h, max |u| / sqrt(g h) over the run and over its second half, particles that left the tank, the
change of the fluid's energy (kinetic + potential above the floor) over the run relative to its
start, the free-surface rows at the first step and over the second half (median, range: the
top row, corners and any interior particle flagged at random), and the run time;
`late_median_max_u`, `late_share_above_0_03`: over the second half's frames, the median of
each frame's fastest particle (/ sqrt(g h)) and the share of frames where it exceeds 0.03, the
statistics of the bursts that a maximum over them does not give;
`max_u_by_quarter`: max |u| / sqrt(g h) in each quarter of the run,
where a slow disorder shows; `density_rms`, `noise_density_corr`, `noise_per_density`: the
RMS of the interior particles' (n - n0)/n0 over the second half, and the correlation and
slope of the pressure noise against it (jaxmps.post.validation.density_noise).
`--save-every` is the frame interval in steps per resolution h/10
(scaled with the resolution; 0 writes every step), `--gammas` the source relaxation (`none`
keeps the preset's). Each of `--variants` (JSON dicts of scene options, e.g. '{"search_lead":
0}') runs every resolution and gamma (a variant's own "gamma" wins). `--method` is the preset:
classic by default (the scene's own default is enhanced). The tank starts at the scheme's rest
state, as the scene does (`scenes.hydrostatic`, `settle`); `--variants '{"settle": 0}'` starts
it on the lattice. Writes experiments/validation/results/hydrostatic[_TAG].{md,csv}.

The floors of a tank at rest with a frame at every step, streamed: `tank_every_step`.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

import jaxmps
from experiments.validation import write_table
from jaxmps import scenes
from jaxmps.core.config import FLUID
from jaxmps.post import validation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolutions", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--gammas", nargs="+", default=["0.2", "1.0"])
    ap.add_argument("--save-every", type=float, nargs="+", default=[5.0])
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--method", default="classic", choices=("classic", "sun", "enhanced"))
    ap.add_argument("--variants", nargs="+", default=["{}"])
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    depth, rows = 0.2, []
    runs = [
        (json.loads(v), g, n, e)
        for v in args.variants
        for g in args.gammas
        for n in args.resolutions
        for e in args.save_every
    ]
    for variant, gamma, n, every in runs:
        options = ({} if gamma == "none" else {"gamma": float(gamma)}) | variant
        s = scenes.hydrostatic(width=0.4, depth=depth, l0=depth / n, method=args.method, **options)
        gamma = float(s.params.gamma)
        save_every = max(1, round(every * n / 10))
        row = dict(
            variant=json.dumps(variant),
            l0=f"h/{n}",
            gamma=gamma,
            save_every=save_every,
            fluid=s.config.n_fluid,
        )
        try:
            r = jaxmps.simulate(s, args.t_end, save_every=save_every, progress=False)
        except jaxmps.SimulationError as exc:
            print(f"h/{n} gamma={gamma} save_every={save_every} {variant}: FAILED: {exc}")
            rows.append({**row, "status": "failed: " + str(exc).split(". To fix")[0]})
            continue
        e = validation.hydrostatic_errors(r)
        sm = r.summary
        fluid = r.kinds == FLUID
        speed = np.linalg.norm(r.velocities[:, fluid], axis=-1).max(axis=1)
        quarters = np.array_split(speed / math.sqrt(9.81 * depth), 4)
        late_speed = speed[len(speed) // 2 :] / math.sqrt(9.81 * depth)
        energy = validation.fluid_energy(r)
        density = validation.density_noise(r, s.config)
        n_surface = np.asarray(r.diagnostics["n_surface"])
        late_surface = n_surface[len(n_surface) // 2 :]
        rows.append(
            dict(
                **row,
                particles=s.config.n_total,
                steps=sm["steps"],
                bottom_p_error=e["bottom_pressure_error"],
                noise_rms_rhogh=e["interior_noise"],
                worst_frame_rms=e["worst_frame_noise"],
                worst_frame_t=e["worst_frame_time"],
                worst_frame_offset=e["worst_frame_offset"],
                noisy_frames=e["noisy_frames"],
                frames=len(r.times),
                max_u_over_sqrt_gh=e["max_speed"],
                late_max_u_over_sqrt_gh=e["late_max_speed"],
                max_u_by_quarter=" / ".join(f"{q.max():.2f}" for q in quarters),
                late_median_max_u=float(np.median(late_speed)),
                late_share_above_0_03=float(np.mean(late_speed > 0.03)),
                escaped=e["escaped"],
                surface_first=int(n_surface[0]),
                surface_late=(
                    f"{np.median(late_surface):.0f} ({late_surface.min()}-{late_surface.max()})"
                ),
                surface_rise_l0=e["surface_rise"],
                **density,
                energy_drift=energy[-1] / energy[0] - 1,
                run_s=sm["run_time_s"],
                ms_per_step=1e3 * sm["time_per_step_s"],
                cg_iter_mean=sm["mean_cg_iterations"],
                status="ok",
            )
        )
        print(rows[-1], flush=True)
    write_table("hydrostatic" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
