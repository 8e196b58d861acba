"""Two runs racing for one output folder: the first run's file must survive every time.

    python -m experiments.validation.race [--rounds 20]

Each round starts `jaxmps run hydrostatic` into a fresh folder and, while it runs, a second
`jaxmps run` into the same folder (without --overwrite in odd rounds, with it in even ones).
A round passes when the first run completes with all its frames, its result.h5 reads back
(checksums included) and the second run was refused with a message and exit code 1, without
a traceback. Writes experiments/validation/results/race.{md,csv}.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

from experiments.validation import write_table
from jaxmps.driver import io

FIRST = ["hydrostatic", "--l0", "0.025", "--t-end", "1.0", "--quiet"]
SECOND = ["hydrostatic", "--l0", "0.025", "--t-end", "0.1", "--quiet"]


def _jaxmps(args: list[str], out: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "jaxmps", "run", *args, "--out", out]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def one_round(k: int, root: str) -> dict:
    out = os.path.join(root, f"race{k}")
    first = _jaxmps(FIRST, out)
    path = os.path.join(out, "result.h5")
    while not os.path.exists(path) and first.poll() is None:  # the first run holds the file
        time.sleep(0.05)
    time.sleep(0.5)
    second = _jaxmps(SECOND + (["--overwrite"] if k % 2 == 0 else []), out)
    _, err2 = second.communicate()
    _, err1 = first.communicate()
    info = io.read_run_info(path)
    result = io.load(path)
    return dict(
        round=k,
        overwrite=k % 2 == 0,
        first_rc=first.returncode,
        first_status=info["status"],
        first_frames=info["frames"],
        first_t=float(result.times[-1]),
        second_rc=second.returncode,
        second_message=err2.strip().splitlines()[-1][:90] if err2.strip() else "",
        traceback="Traceback" in err1 + err2,
        ok=first.returncode == 0
        and info["status"] == "complete"
        and float(result.times[-1]) >= 1.0 - 1e-9  # t_end, rounded up to whole frames
        and second.returncode == 1
        and "Traceback" not in err1 + err2,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=20)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as root:
        rows = []
        for k in range(args.rounds):
            rows.append(one_round(k, root))
            print(rows[-1], flush=True)
    print(f"{sum(r['ok'] for r in rows)} of {len(rows)} rounds kept the first run's file")
    write_table("race", rows)


if __name__ == "__main__":
    main()
