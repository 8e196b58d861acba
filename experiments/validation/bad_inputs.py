"""The bad-input probe: what a demanding new user tries, run as separate processes.

    python -m experiments.validation.bad_inputs

Each case runs `jaxmps ...` or a Python snippet (which catches ValueError and TypeError, as
a caller of the API would) in a scratch folder that may hold a finished
run, and is classified: a clear message (exit code 1 or 2, stderr names what to change, no
traceback), a traceback, or data loss (a result.h5 that existed changed). Writes
experiments/validation/results/bad_inputs.{md,csv}.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile

from experiments.validation import write_table

TANK = ["hydrostatic", "--l0", "0.05", "--t-end", "0.02", "--quiet"]
PY = [sys.executable, "-c"]
# a Python caller catches what the API raises: ValueError and TypeError are its messages
CAUGHT = (
    "import sys\ntry:\n    {}\nexcept (ValueError, TypeError) as e:\n"
    "    print(type(e).__name__ + ': ' + str(e), file=sys.stderr)\n    sys.exit(1)\n"
)
JAXMPS = [sys.executable, "-m", "jaxmps"]
SNIPPET = "import jaxmps; from jaxmps import scenes; s = scenes.hydrostatic(l0=0.05); "
PROBED = (
    "import jaxmps; from jaxmps import PressureProbe, scenes; "
    "s = scenes.hydrostatic(l0=0.05, probes=[PressureProbe('p', 0.1, 0.05)]); "
)


def cases(done: str) -> list[tuple[str, list[str], str]]:
    """(name, command, words the message must hold); `done` holds a finished run."""
    run = [*JAXMPS, "run", *TANK]
    return [
        ("run into a finished run", [*run, "--out", done], "--overwrite"),
        (
            "--save-every -3 into a finished run",
            [*run, "--out", done, "--save-every", "-3"],
            "save",
        ),
        ("--set rho=0", [*run, "--out", "x1", "--set", "rho=0"], "rho"),
        ("--set nu=-1", [*run, "--out", "x2", "--set", "nu=-1"], "nu"),
        ("--set courant_limit=-1", [*run, "--out", "x3", "--set", "courant_limit=-1"], "courant"),
        ("--set gravity=nan", [*run, "--out", "x4", "--set", "gravity=nan"], "gravity"),
        ("--set cg_maxiter=x", [*run, "--out", "x5", "--set", "cg_maxiter=x"], "cg_maxiter"),
        ("--set rho=1e-300", [*run, "--out", "x6", "--set", "rho=-1e-300"], "rho"),
        ("--t-end nan", [*JAXMPS, "run", "hydrostatic", "--t-end", "nan", "--out", "x7"], "t_end"),
        ("--l0 1e-6", [*JAXMPS, "run", "hydrostatic", "--l0", "1e-6", "--out", "x8"], "l0"),
        ("--dt 1e-12", [*run, "--out", "x9", "--dt", "1e-12"], "dt"),
        ("--save-interval 5", [*run, "--out", "x10", "--save-interval", "5"], "save_interval"),
        ("out is a file", [*run, "--out", "afile"], "file"),
        ("out under a file", [*run, "--out", "afile/sub"], "file"),
        ("plot an empty file", [*JAXMPS, "plot", "empty.h5"], "HDF5"),
        ("plot a text file", [*JAXMPS, "plot", "text.h5"], "HDF5"),
        ("resume an empty folder", [*JAXMPS, "run", "--resume", "nothing"], "resume"),
        ("case not UTF-8", [*JAXMPS, "run", "latin1.toml"], "UTF-8"),
        ("case with an unknown key", [*JAXMPS, "run", "unknown.toml"], "nosuch"),
        ("record outside the case", [*JAXMPS, "run", "outside.toml"], "--allow-record"),
        ("probe name with /", [*JAXMPS, "run", "slash.toml"], "probe"),
        (
            "calibrate --fit nosuch",
            [*JAXMPS, "calibrate", "calib.toml", "--fit", "nosuch=0:1"],
            "nosuch",
        ),
        (
            "simulate save_every=0.01",
            [*PY, SNIPPET + "jaxmps.simulate(s, 0.02, save_every=0.01)"],
            "save_every",
        ),
        (
            "simulate save_every=0",
            [*PY, SNIPPET + "jaxmps.simulate(s, 0.02, save_every=0)"],
            "save_every",
        ),
        (
            "simulate save_every=10**9",
            [*PY, SNIPPET + "jaxmps.simulate(s, 0.02, save_every=10**9)"],
            "save_every",
        ),
        ("rollout 2.5 steps", [*PY, SNIPPET + "jaxmps.rollout(s, 2.5)"], "n_steps"),
        ("rollout -1 steps", [*PY, SNIPPET + "jaxmps.rollout(s, -1)"], "n_steps"),
        (
            "calibrate an empty record",
            [*PY, PROBED + "jaxmps.calibrate(s, {'p': ([], [])}, {'gamma': (0, 1)})"],
            "record",
        ),
        (
            "scene rho='1e3' from Python",
            [*PY, "from jaxmps import scenes; scenes.hydrostatic(rho='1e3')"],
            "rho",
        ),
        (
            "scene l0=True from Python",
            [*PY, "from jaxmps import scenes; scenes.hydrostatic(l0=True)"],
            "l0",
        ),
    ]


FILES = {
    "afile": "not a folder",
    "text.h5": "just text",
    "latin1.toml": b"# caf\xe9\n[scene]\nname = 'hydrostatic'\n",
    "unknown.toml": "nosuch = 1\n[scene]\nname = 'hydrostatic'\n",
    "outside.toml": "[scene]\nname = 'hydrostatic'\n[[experiment]]\nfile = '/etc/passwd'\n"
    "probe = 'p'\n",
    "slash.toml": "[scene]\nname = 'hydrostatic'\n[[probes]]\ntype = 'pressure'\nname = 'a/b'\n"
    "x = 0.1\ny = 0.05\n",
    "calib.toml": "l0 = 0.05\n[scene]\nname = 'hydrostatic'\n[[probes]]\ntype = 'pressure'\n"
    "name = 'p'\nx = 0.1\ny = 0.05\n[[experiment]]\nfile = 'rec.csv'\nprobe = 'p'\n",
    "rec.csv": "0,1\n0.01,2\n",
    "empty.h5": "",
}


def _digest(path: str) -> str | None:
    return hashlib.sha256(open(path, "rb").read()).hexdigest() if os.path.exists(path) else None


def main() -> None:
    with tempfile.TemporaryDirectory() as root:
        os.chdir(root)
        for name, text in FILES.items():
            with open(name, "wb") as f:
                f.write(text if isinstance(text, bytes) else text.encode())
        os.makedirs("nothing")
        subprocess.run([*JAXMPS, "run", *TANK, "--out", "done"], check=True)
        rows = []
        for name, command, words in cases("done"):
            before = _digest("done/result.h5")
            if command[:2] == PY:
                command = [*PY, CAUGHT.format(command[2])]
            p = subprocess.run(command, capture_output=True, text=True, timeout=600)
            lost = _digest("done/result.h5") != before
            traceback = "Traceback" in p.stderr
            clear = p.returncode != 0 and not traceback and words in p.stderr
            rows.append(
                dict(
                    case=name,
                    exit=p.returncode,
                    outcome="data lost"
                    if lost
                    else "traceback"
                    if traceback
                    else "clear message"
                    if clear
                    else "unclear",
                    message=(p.stderr.strip().splitlines() or [""])[-1][:110],
                )
            )
            print(rows[-1], flush=True)
            for k in range(1, 11):
                shutil.rmtree(f"x{k}", ignore_errors=True)
        os.chdir("/")
    counts = {
        o: sum(r["outcome"] == o for r in rows)
        for o in ("clear message", "unclear", "traceback", "data lost")
    }
    print(counts)
    write_table("bad_inputs", rows)


if __name__ == "__main__":
    main()
