"""Dam break (Martin & Moyce 1952, n^2 = 2): surge front Z(T) at several resolutions.

    python -m experiments.validation.dam_break_front [--resolutions 10 20 40] [--gammas 0.2 1.0]
        [--tag NAME]

For each resolution a/n and source relaxation gamma: the RMS error of Z over the data points,
raw and after the best time shift |dT| <= 0.3 (the experiment's time origin is uncertain), the
run time (compile separate), particle count, steps and mean CG iterations. Writes
experiments/validation/results/dam_break_front[_TAG].{md,csv,png}. The method is sun
(`experiments.REFERENCE_METHOD`; another with `--set 'method="enhanced"'`): gamma 0.1 is the sun
preset.
"""

from __future__ import annotations

import argparse
import os

import jaxmps
from experiments import REFERENCE_METHOD
from experiments.validation import RESULTS, scene_options, write_table
from jaxmps import scenes
from jaxmps.post import plotting, validation
from jaxmps.scenes.dam_break import A_KOSHIZUKA_OKA

A = A_KOSHIZUKA_OKA


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolutions", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--gammas", type=float, nargs="+", default=[0.2, 1.0])
    ap.add_argument("--t-end", type=float, default=0.28)
    ap.add_argument("--set", nargs="*", default=[], help="scene options KEY=VALUE (JSON values)")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    options = {"method": REFERENCE_METHOD, **scene_options(args.set)}
    rows, curves = [], []
    for gamma in args.gammas:
        for n in args.resolutions:
            s = scenes.dam_break(l0=A / n, gamma=gamma, **options)
            try:
                r = jaxmps.simulate(s, args.t_end, save_every=max(1, n // 10), progress=False)
            except jaxmps.SimulationError as exc:
                print(f"a/{n} gamma={gamma}: FAILED: {exc}")
                rows.append(dict(l0=f"a/{n}", gamma=gamma, fluid=s.config.n_fluid, status="failed"))
                continue
            e = validation.dam_break_errors(r)
            curves.append((f"a/{n}, gamma={gamma:g}", e))
            sm = r.summary
            rows.append(
                dict(
                    l0=f"a/{n}",
                    gamma=gamma,
                    fluid=s.config.n_fluid,
                    particles=s.config.n_total,
                    steps=sm["steps"],
                    dt_ms=1e3 * sm["dt"],
                    rms_raw=e["rms_raw"],
                    rms_shifted=e["rms_shifted"],
                    shift_dT=e["shift"],
                    compile_s=sm["compile_time_s"],
                    run_s=sm["run_time_s"],
                    ms_per_step=1e3 * sm["time_per_step_s"],
                    cg_iter_mean=sm["mean_cg_iterations"],
                    status="ok",
                )
            )
            print(rows[-1], flush=True)
    name = "dam_break_front" + (f"_{args.tag}" if args.tag else "")
    write_table(name, rows)
    plotting.front_plot(curves, validation.martin_moyce(), os.path.join(RESULTS, f"{name}.png"))


if __name__ == "__main__":
    main()
