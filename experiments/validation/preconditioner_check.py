"""Do the validation results hold with the multigrid preconditioner? The same validation runs
with `preconditioner="multigrid"` (the default) and `"jacobi"` (the previous default).

    python -m experiments.validation.preconditioner_check [--dam-break 20 ...]
        [--hydrostatic 20 ...]
        [--t-dam-break 0.4] [--t-hydrostatic 1.0] [--methods sun classic]
        [--preconditioners multigrid jacobi] [--dtypes float64] [--tag NAME]

Rows: dam break a/n against Martin & Moyce (front RMS after the best time shift, the issue-1
measure) and the tank at rest h/n (bottom pressure error, interior noise / rho g h), each with
the mean CG iterations per step, the compile time, the run time and ms per step.
Both preconditioners solve the same system to the same tolerance (1e-8), so the numbers should
agree to the chaos of the particle motion, and only the iterations and time change.
`--dtypes float64 float32` runs the same cases in float32 as well (CG tolerance 1e-5 there, the
float32 default): the same question for the float32 fast path. Writes
experiments/validation/results/preconditioner_check[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse

import jaxmps
from experiments import LATTICE_START
from experiments.validation import write_table
from jaxmps import scenes
from jaxmps.post import validation


def run(
    kind: str, n: int, method: str, preconditioner: str, t_end: float, dtype: str = "float64"
) -> dict:
    options = dict(method=method, preconditioner=preconditioner, dtype=dtype)
    if kind == "dam break":
        s = scenes.dam_break(l0=0.146 / n, **options)
    else:
        s = scenes.hydrostatic(width=0.4, depth=0.2, l0=0.2 / n, **(LATTICE_START | options))
    r = jaxmps.simulate(s, t_end, save_every=max(1, n // 4), progress=False)
    sm = r.summary
    row = dict(
        case=f"{kind} 1/{n}",
        method=method,
        preconditioner=preconditioner,
        dtype=dtype,
        fluid=s.config.n_fluid,
        steps=sm["steps"],
        cg_iter_mean=sm["mean_cg_iterations"],
        compile_s=sm["compile_time_s"],
        run_s=sm["run_time_s"],
        ms_per_step=1e3 * sm["time_per_step_s"],
    )
    if kind == "dam break":
        row["front_rms_shifted"] = validation.dam_break_errors(r)["rms_shifted"]
    else:
        e = validation.hydrostatic_errors(r)
        row["bottom_p_error"] = e["bottom_pressure_error"]
        row["noise_rms_rhogh"] = e["interior_noise"]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dam-break", type=int, nargs="+", default=[20], help="resolutions a/n")
    ap.add_argument("--hydrostatic", type=int, nargs="+", default=[20], help="resolutions h/n")
    ap.add_argument("--t-dam-break", type=float, default=0.4)
    ap.add_argument("--t-hydrostatic", type=float, default=1.0)
    ap.add_argument("--methods", nargs="+", default=["sun", "classic"])
    ap.add_argument("--preconditioners", nargs="+", default=["multigrid", "jacobi"])
    ap.add_argument("--dtypes", nargs="+", default=["float64"], choices=["float64", "float32"])
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    rows = []
    for method in args.methods:
        for pc in args.preconditioners:
            for dtype in args.dtypes:
                for kind, n, t_end in [
                    *(("dam break", n, args.t_dam_break) for n in args.dam_break),
                    *(("tank at rest", n, args.t_hydrostatic) for n in args.hydrostatic),
                ]:
                    rows.append(run(kind, n, method, pc, t_end, dtype))
                    print(rows[-1], flush=True)
    write_table("preconditioner_check" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
