"""Command line.

jaxmps run SCENE|CASE.toml [options]   run, write result.h5 (+ .xmf), figures, summary
jaxmps run --resume DIR                continue an interrupted run
jaxmps animate RESULT.h5               MP4 (ffmpeg) or GIF
jaxmps plot RESULT.h5                  probe histories and summary figures
jaxmps calibrate CASE.toml --fit ...   fit parameters to a case's measured records
jaxmps sweep CASE.toml --vary KEY=SPEC one ensemble over motion or parameter values
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import sys
import time

import jax

from jaxmps import scenes
from jaxmps.app import casefile, sweep
from jaxmps.app.casefile import CONFIG_KEYS, CaseError
from jaxmps.core.presets import DEFAULT, PARAM_KEYS, PRESETS

INTERRUPTED = 130  # exit status after Ctrl-C (128 + SIGINT)

__all__ = ["main", "parse_overrides", "CONFIG_KEYS"]


def _scene_help() -> str:
    lines = ["scenes and their parameters (--set key=value):"]
    for name, fn in scenes.SCENES.items():
        params = inspect.signature(fn).parameters
        keys = ", ".join(f"{k}={params[k].default}" for k in casefile.scene_keys(fn) if k in params)
        lines.append(f"  {name}: {keys}")
    lines.append("  sloshing also: amplitude, period, ramp (of a sway; default A = 0.005 L at T1)")
    lines.append("  any scene: " + ", ".join(sorted((CONFIG_KEYS - {"probes"}) | set(PARAM_KEYS))))
    lines.append("")
    lines.append(
        "case files: jaxmps run CASE.toml (experiments/validation/cases/, docs/case-files.md);"
    )
    lines.append("restart: jaxmps run --resume DIR continues an interrupted run in DIR")
    return "\n".join(lines)


def _parse_value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_overrides(scene_name: str, items: list[str]) -> dict:
    """`key=value` strings -> kwargs for the scene function; unknown keys are refused
    (the allowed keys are `casefile.allowed_override_keys`)."""
    allowed = casefile.allowed_override_keys(scene_name)
    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        key = key.strip().replace("-", "_")
        if key not in allowed:
            raise SystemExit(
                f"unknown parameter {key!r} for scene {scene_name!r}; allowed: "
                + ", ".join(sorted(allowed))
            )
        out[key] = _parse_value(value)
    return out


def _is_case_file(text: str) -> bool:
    return text.endswith(".toml")


def case_for_args(args: argparse.Namespace) -> tuple[casefile.Case, str]:
    """The case `jaxmps run` is asked for (a scene name with --set overrides, or a TOML case
    file with the command-line options on top) and the name of its default output folder."""
    if _is_case_file(args.scene):
        try:
            case = casefile.load_case(args.scene, getattr(args, "allow_record", None) or ())
            casefile.apply_overrides(case, parse_overrides(case.scene, args.set or []))
        except CaseError as exc:
            raise SystemExit(f"invalid case: {exc}") from None
        for key in ("method", "l0", "dt", "t_end"):
            if getattr(args, key) is not None:
                setattr(case, key, getattr(args, key))
        name = os.path.splitext(os.path.basename(args.scene))[0]
    else:
        if args.scene not in scenes.SCENES:
            raise SystemExit(
                f"unknown scene {args.scene!r}; choose one of {', '.join(sorted(scenes.SCENES))} "
                "or give a case file ending in .toml"
            )
        overrides = parse_overrides(args.scene, args.set or [])
        overrides = scenes.command_line(args.scene, overrides)
        motion = overrides.pop("motion", None)
        probes = overrides.pop("probes", None)
        try:
            case = casefile.case_from_overrides(
                args.scene,
                overrides,
                method=args.method or DEFAULT,
                l0=args.l0,
                dt=args.dt,
                t_end=args.t_end,
                motion=motion,
                probes=probes,
            )
        except CaseError as exc:
            raise SystemExit(f"invalid scene: {exc}") from None
        name = args.scene
    case.t_end = case.run_t_end
    return case, name


def _say(args: argparse.Namespace, text: str) -> None:
    """Human-readable lines: stdout normally, stderr under --json, nothing under --quiet."""
    if not args.quiet:
        print(text, file=sys.stderr if args.json else sys.stdout)


def run(args: argparse.Namespace) -> int:
    """`jaxmps run`: a scene or case file, or --resume DIR."""
    if args.resume:
        return resume(args)
    if not args.scene:
        raise SystemExit("jaxmps run needs a scene name, a case file (.toml) or --resume DIR")
    case, name = case_for_args(args)
    out = args.out or case.output.get("dir") or os.path.join("results", name)
    outputs = dict(
        save_every=args.save_every or case.output.get("save_every"),
        save_interval=args.save_interval or case.output.get("save_interval"),
    )
    if args.save_every and args.save_interval:
        raise SystemExit("give --save-every (steps) or --save-interval (seconds), not both")
    if args.save_every or args.save_interval:  # the command line's overrides the case's
        outputs = dict(save_every=args.save_every, save_interval=args.save_interval)
    try:
        scene = casefile.build_scene(case)
    except CaseError as exc:
        raise SystemExit(str(exc)) from None
    return _execute(args, scene, case, out, outputs, resume=False)


def resume(args: argparse.Namespace) -> int:
    """`jaxmps run --resume DIR`: rebuild the scene from the case stored in DIR/result.h5 and
    continue from its last complete frame."""
    from jaxmps.driver import io

    if args.scene:
        raise SystemExit("give either a scene / case file or --resume DIR, not both")
    keys = ("method", "l0", "dt", "out", "save_every", "save_interval", "set")
    given = [k for k in keys if getattr(args, k)]
    if given:
        raise SystemExit(
            "--resume continues the run as it was set up; leave out "
            + ", ".join("--" + k.replace("_", "-") for k in given)
            + " (only --t-end may extend it)"
        )
    path = args.resume
    if os.path.isdir(path):
        path = os.path.join(path, "result.h5")
    if not os.path.exists(path):
        raise SystemExit(f"nothing to resume: {path} does not exist")
    info = io.read_run_info(path)
    if info["case"] is None or (info["save_every"] is None and info["save_interval"] is None):
        raise SystemExit(
            f"{path} holds no restart information (written by simulate() without a case, or "
            "by an older jaxmps); run it again"
        )
    try:
        case = casefile.loads_case(info["case"])
        scene = casefile.build_scene(case)
    except CaseError as exc:
        raise SystemExit(f"{path}: the stored case no longer builds: {exc}") from None
    if args.t_end is not None:
        case.t_end = args.t_end
    else:
        case.t_end = info["t_end"]
    _say(args, f"resuming {path} ({info['status']}, {info['frames']} frames)")
    return _execute(args, scene, case, os.path.dirname(path) or ".", {}, resume=True)


def _step_words(scene, outputs: dict) -> str:
    dt = float(scene.params.dt)
    if scene.meta.get("dt_fixed") or outputs.get("save_every"):
        return f"dt = {dt:.4g} s"
    return f"dt adaptive from {dt:.4g} s"


def _execute(args, scene, case, out: str, outputs: dict, *, resume: bool) -> int:
    from jaxmps.driver import io
    from jaxmps.driver.simulate import SimulationError, simulate
    from jaxmps.post import plotting

    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:  # a file where the folder should be, or under one
        print(f"error: cannot use {out!r} as the output directory: {exc.strerror}", file=sys.stderr)
        return 1
    c = scene.config
    t_end = case.t_end
    _say(
        args,
        f"{scene.name} ({case.method}): {c.n_fluid} fluid + {c.n_wall} wall + "
        f"{c.n_dummy} dummy particles, l0 = {c.l0:.4g} m, {_step_words(scene, outputs)}, "
        f"t_end = {t_end} s -> {out}",
    )
    h5 = os.path.join(out, "result.h5")
    t0 = time.perf_counter()
    try:
        result = simulate(
            scene,
            t_end,
            out=out,
            **outputs,
            progress=not args.quiet,
            resume=resume,
            case=casefile.case_to_toml(case.resolved()),
            overwrite=getattr(args, "overwrite", False),
        )
    except KeyboardInterrupt:
        info = io.read_run_info(h5)
        print(
            f"interrupted: {info['frames']} frames (to t = {info['last_time']:.4g} s) are kept "
            f"in {h5}; continue with: jaxmps run --resume {out}",
            file=sys.stderr,
        )
        return INTERRUPTED
    except (SimulationError, ValueError, TypeError, io.ResultExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    summary = dict(
        result.summary,
        scene=scene.name,
        method=case.method,
        wall_time_s=wall,
        t_end=float(result.times[-1]),
        frames=len(result.times),
        resumed=resume,
        compile_cache=_cache_summary(args),
    )
    summary.update(scenes.validate(result))
    reference, problems = casefile.experiment_references(case)
    for p in problems:
        print(f"warning: {p}", file=sys.stderr)
    files = {"result": h5, "paraview": os.path.join(out, "result.xmf")}
    summary["files"] = files
    summary_path = os.path.join(out, "summary.json")
    with open(summary_path, "w") as f:  # written before the figures: a plot that fails
        json.dump(summary, f, indent=2)  # loses neither the run nor its summary
    try:
        files.update(plotting.summary_figures(result, out, reference))
        files.update(scenes.figures(result, out))
    except Exception as exc:  # noqa: BLE001 (any plotting failure: report, keep the run)
        print(f"warning: figures not written ({type(exc).__name__}: {exc})", file=sys.stderr)
    with open(summary_path, "w") as f:
        json.dump(summary, f, indent=2)
    if args.json:
        print(json.dumps(summary, indent=2))
    elif args.quiet:
        print(summary_path)
    else:
        print(
            f"{summary['steps']} steps in {wall:.1f} s "
            f"({summary['time_per_step_s'] * 1e3:.2f} ms/step, "
            f"mean CG {summary['mean_cg_iterations']:.1f} it); wrote "
            + ", ".join(files.values())
            + f"; summary: {summary_path}"
        )
    return 0


def _add_cache_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cache-dir",
        default=None,
        help="persistent compilation cache (default $JAXMPS_CACHE_DIR or ~/.cache/jaxmps/xla)",
    )
    p.add_argument(
        "--no-cache", action="store_true", help="compile afresh, without the persistent cache"
    )


def _cache_summary(args: argparse.Namespace) -> dict | None:
    """Where the compiled programs came from: the cache directory, programs loaded from it,
    programs written to it, compile seconds saved (None with --no-cache)."""
    if args.no_cache:
        return None
    from jaxmps.driver import compile_cache

    now = compile_cache.statistics()
    counts = {k: now[k] - args.cache_counts[k] for k in now}  # this command's only
    return dict(directory=str(args.cache_dir), **counts)


def _result_path(path: str) -> str:
    if os.path.isdir(path):
        path = os.path.join(path, "result.h5")
    if not os.path.exists(path):
        raise SystemExit(f"no result file at {path}")
    return path


def animate_command(args: argparse.Namespace) -> int:
    """`jaxmps animate RESULT`: an MP4 (ffmpeg) or GIF of the particles."""
    from jaxmps.driver import io
    from jaxmps.post.animate import animate

    result = io.load(_result_path(args.result))
    try:
        path = animate(result, args.out, fps=args.fps, stride=args.stride)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    print(path)
    return 0


def plot_command(args: argparse.Namespace) -> int:
    """`jaxmps plot RESULT`: snapshots, diagnostics, probe histories with the case's
    experiment records, and the dam-break front."""
    from jaxmps.driver import io
    from jaxmps.post import plotting

    path = _result_path(args.result)
    result = io.load(path)
    reference = None
    if result.case:
        try:
            reference, problems = casefile.experiment_references(casefile.loads_case(result.case))
        except CaseError as exc:
            problems = [f"the stored case does not parse ({exc}); no experiment overlay"]
        for p in problems:
            print(f"warning: {p}", file=sys.stderr)
    out = args.out or os.path.dirname(path) or "."
    files = plotting.summary_figures(result, out, reference)
    files.update(scenes.figures(result, out))
    for f in files.values():
        print(f)
    return 0


def _parse_fit(items: list[str]) -> dict:
    """--fit KEY=LO:HI -> {KEY: (LO, HI)}."""
    fit = {}
    for item in items:
        key, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            if not (sep and sep2):
                raise ValueError
            fit[key.strip()] = (float(lo), float(hi))
        except ValueError:
            raise SystemExit(
                f"--fit expects KEY=LO:HI (e.g. shift_coefficient=0.001:0.05), got {item!r}"
            ) from None
    return fit


def calibrate_command(args: argparse.Namespace) -> int:
    """`jaxmps calibrate CASE --fit KEY=LO:HI`: `jaxmps.app.calibrate_case` on the case the
    arguments name; prints its summary (or one line per probe and the fitted values)."""
    from jaxmps.app.calibrate import CalibrationError
    from jaxmps.app.calibrate_case import calibrate_case

    case, name = case_for_args(args)
    fit = _parse_fit(args.fit or [])
    try:
        summary = calibrate_case(
            case,
            fit,
            probes=args.probe,
            out=args.out or os.path.join("results", f"{name}-calibration"),
            iterations=args.iterations,
            learning_rate=args.lr,
            smooth=args.smooth,
            truncate=args.truncate,
            checkpoint=args.checkpoint,
            t_from=args.t_from,
            starts=args.starts,
            progress=False if args.quiet else (sys.stderr if args.json else True),
            say=lambda text: _say(args, text),
        )
    except (CaseError, ValueError) as exc:
        raise SystemExit(str(exc)) from None
    except CalibrationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    summary["compile_cache"] = _cache_summary(args)
    with open(summary["files"]["summary"], "w") as f:
        json.dump(summary, f, indent=2)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    for k, e in summary["errors"].items():
        tag = "fitted" if e["fitted"] else "check "
        _say(
            args,
            f"{tag} {k}: RMS {e['rms_before']:.4g} -> {e['rms_after']:.4g} "
            f"({e['rms_before_over_std']:.3f} -> {e['rms_after_over_std']:.3f} of the "
            "record's std)",
        )
    _say(
        args,
        "fitted "
        + ", ".join(f"{k} = {v:.6g}" for k, v in summary["values"].items())
        + f"; wrote {', '.join(summary['files'].values())}",
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    # the command owns its process: float64 scenes are the default, so x64 is on from the
    # start (jaxmps.core.precision would otherwise switch it on, with a notice, at the first scene)
    jax.config.update("jax_enable_x64", True)
    args = build_parser().parse_args(argv)
    return _run_parsed(args, own_process=argv is None)


def build_parser() -> argparse.ArgumentParser:
    """The command line: run, animate, plot, calibrate, sweep."""
    parser = argparse.ArgumentParser(prog="jaxmps", description="2D MPS free-surface flow on JAX")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "run",
        help="run a scene and write HDF5, plots and a summary",
        epilog=_scene_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "scene",
        nargs="?",
        help="a scene (" + ", ".join(sorted(scenes.SCENES)) + ") or a case file CASE.toml",
    )
    p.add_argument("--method", choices=sorted(PRESETS), default=None, help=f"preset ({DEFAULT})")
    p.add_argument("--l0", type=float, default=None, help="particle spacing [m]")
    p.add_argument("--t-end", type=float, default=None, help="simulated time [s]")
    p.add_argument(
        "--dt", type=float, default=None, help="a fixed time step [s] (default: adaptive)"
    )
    p.add_argument("--out", default=None, help="output directory (default results/<scene>)")
    p.add_argument(
        "--save-every", type=int, default=None, help="steps between frames (a fixed step)"
    )
    p.add_argument(
        "--save-interval",
        type=float,
        default=None,
        help="seconds between frames (default t_end/50; with --dt a whole number of steps)",
    )
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="scene/config parameter")
    p.add_argument(
        "--allow-record",
        action="append",
        metavar="FILE",
        help="a measured record outside the case file's folder that its [[experiment]] may read",
    )
    p.add_argument("--resume", metavar="DIR", help="continue the interrupted run in DIR")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a finished or interrupted run already in the output directory",
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--json", action="store_true", help="print only the JSON summary on stdout")
    _add_cache_options(p)
    p.set_defaults(func=run)

    a = sub.add_parser("animate", help="MP4 (ffmpeg) or GIF of a result, coloured by pressure")
    a.add_argument("result", help="result.h5 or its directory")
    a.add_argument("--out", default=None, help="output .mp4 or .gif (default: next to it)")
    a.add_argument("--fps", type=int, default=10, help="frames per second (10)")
    a.add_argument("--stride", type=int, default=1, help="use every n-th frame (1)")
    a.set_defaults(func=animate_command)

    q = sub.add_parser("plot", help="snapshots, diagnostics and probe histories of a result")
    q.add_argument("result", help="result.h5 or its directory")
    q.add_argument("--out", default=None, help="output directory (default: the result's)")
    q.set_defaults(func=plot_command)

    c = sub.add_parser(
        "calibrate",
        help="fit parameters to a case's measured records by gradient",
        description="Fit Params (gamma, shift_coefficient, motion.amplitude, motion.omega, "
        "motion.phase, ...) and a time_offset to the [[experiment]] records of a case file, "
        "by Adam through the differentiable rollout.",
    )
    c.add_argument("scene", help="a case file CASE.toml with [[experiment]] records (or a scene)")
    c.add_argument("--fit", action="append", metavar="KEY=LO:HI", help="a parameter and its bounds")
    c.add_argument("--probe", action="append", help="fit to this probe's record (default: all)")
    c.add_argument("--method", choices=sorted(PRESETS), default=None, help="preset")
    c.add_argument("--l0", type=float, default=None, help="particle spacing [m]")
    c.add_argument("--dt", type=float, default=None, help="time step [s]")
    c.add_argument("--t-end", type=float, default=None, help="end of the fitted window [s]")
    c.add_argument("--t-from", type=float, default=0.0, help="start of the fitted window [s]")
    c.add_argument("--iterations", type=int, default=20, help="optimizer iterations (20)")
    c.add_argument("--lr", type=float, default=0.1, help="Adam learning rate on the logit (0.1)")
    c.add_argument(
        "--starts",
        type=int,
        default=1,
        help="a multi-start fit: K starts spread over the bounds, run as one ensemble (1)",
    )
    c.add_argument(
        "--smooth", type=float, default=None, help="moving average of the simulation [s]"
    )
    c.add_argument("--checkpoint", type=int, default=None, help="steps per checkpoint (sqrt)")
    c.add_argument(
        "--truncate",
        type=int,
        default=None,
        help="truncated backpropagation over windows of this many steps (for long rollouts)",
    )
    c.add_argument("--set", action="append", metavar="KEY=VALUE", help="scene/config parameter")
    c.add_argument("--allow-record", action="append", metavar="FILE", help="as for jaxmps run")
    c.add_argument("--out", default=None, help="output directory")
    c.add_argument("--quiet", action="store_true", help="no progress lines")
    c.add_argument("--json", action="store_true", help="print only the JSON summary on stdout")
    _add_cache_options(c)
    c.set_defaults(func=calibrate_command)
    _add_cache_options(sweep.add_parser(sub))
    return parser


def _run_parsed(args: argparse.Namespace, own_process: bool) -> int:
    """The command `args` names, with its compile cache set up first (own_process: called
    as the `jaxmps` command, which may leave at once after Ctrl-C)."""
    if hasattr(args, "no_cache"):  # before anything compiles
        from jaxmps.driver import compile_cache

        if args.no_cache:  # also a cache JAX_COMPILATION_CACHE_DIR would name
            compile_cache.disable()
        else:
            try:
                args.cache_dir = compile_cache.enable(args.cache_dir)
            except compile_cache.CacheError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 1
            args.cache_counts = compile_cache.statistics()
    from jaxmps.driver import io

    try:
        rc = args.func(args)
    except (io.ResultFileError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if rc == INTERRUPTED and own_process:
        # Ctrl-C: the result file is closed by now. Interrupting XLA (in a compilation, say)
        # can leave it in a state that crashes at interpreter teardown, so leave directly.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    return rc


if __name__ == "__main__":
    sys.exit(main())
