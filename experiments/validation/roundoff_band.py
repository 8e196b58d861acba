"""How far a rounding-level change moves the validation numbers (the particle chaos band).

    python -m experiments.validation.roundoff_band [--n 50] [--t-end 0.3] [--methods classic]
        [--dtypes float64 float32] [--leads 0.0 0.5 0.3] [--tag NAME]

The dam break a/n against Martin & Moyce, as in preconditioner_check.py, once per
Config.search_lead. The look-ahead changes no neighbour set (every table is exact), only the
order in which the table lists them, so the sums round differently: what changes in the front
error is the chaos of the particle motion amplifying that rounding, not a change of the
method. Writes results/roundoff_band[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse

import jaxmps
from experiments.validation import write_table
from jaxmps import scenes
from jaxmps.post import validation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--t-end", type=float, default=0.3)
    ap.add_argument("--methods", nargs="+", default=["classic"])
    ap.add_argument("--dtypes", nargs="+", default=["float64", "float32"])
    ap.add_argument("--leads", nargs="+", type=float, default=[0.0, 0.5, 0.3])
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    rows = []
    for method in args.methods:
        for dtype in args.dtypes:
            for lead in args.leads:
                options = dict(method=method, dtype=dtype, search_lead=lead)
                s = scenes.dam_break(l0=0.146 / args.n, **options)
                r = jaxmps.simulate(s, args.t_end, save_every=max(1, args.n // 4), progress=False)
                rows.append(
                    dict(
                        case=f"dam break 1/{args.n}",
                        method=method,
                        dtype=dtype,
                        search_lead=lead,
                        steps=r.summary["steps"],
                        cg_iter_mean=r.summary["mean_cg_iterations"],
                        front_rms_shifted=validation.dam_break_errors(r)["rms_shifted"],
                    )
                )
                print(rows[-1], flush=True)
    write_table("roundoff_band" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
