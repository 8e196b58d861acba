import json

import pytest

from jaxmps.app import cli
from jaxmps.driver import io


def test_cli_run_writes_readable_results(tmp_path):
    out = tmp_path / "run"
    rc = cli.main(
        [
            "run",
            "dam-break",
            "--l0",
            str(0.146 / 8),
            "--t-end",
            "0.05",
            "--out",
            str(out),
            "--quiet",
            "--set",
            "gamma=0.3",
        ]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] > 0 and summary["particles"] > 0
    assert "rms_shifted" in summary["front_vs_martin_moyce"]
    for name in ("snapshots.png", "front.png"):
        assert (out / name).stat().st_size > 1000
    r = io.load(out / "result.h5")
    assert r.params["gamma"] == pytest.approx(0.3)
    assert r.positions.shape[0] == len(r.times) >= 2


def test_cli_rejects_unknown_parameter():
    with pytest.raises(SystemExit, match="unknown parameter 'colision'"):
        cli.main(["run", "hydrostatic", "--set", "colision=false"])


def test_cli_help_lists_scenes(capsys):
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    text = capsys.readouterr().out
    assert "dam-break" in text and "hydrostatic" in text and "tank_width" in text


def test_cli_second_process_loads_compiled_programs_from_the_cache(tmp_path):
    """A second process running the same scene loads its programs from the persistent cache
    (no compile, none written) and computes bit-identical frames."""
    import os
    import subprocess
    import sys

    import numpy as np

    env = dict(os.environ, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    summaries, frames = [], []
    for run in ("first", "second"):
        out = tmp_path / run
        args = ["run", "hydrostatic", "--l0", "0.05", "--t-end", "0.01", "--out", str(out)]
        args += ["--json", "--quiet", "--cache-dir", str(tmp_path / "cache")]
        done = subprocess.run(
            [sys.executable, "-m", "jaxmps.app.cli", *args], env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr
        summaries.append(json.loads(done.stdout)["compile_cache"])
        frames.append(io.load(out / "result.h5"))
    first, second = summaries
    assert first["writes"] >= 1 and first["hits"] == 0
    assert second["hits"] == first["writes"] and second["writes"] == 0
    assert second["directory"] == str(tmp_path / "cache")
    np.testing.assert_array_equal(frames[0].positions, frames[1].positions)
    np.testing.assert_array_equal(frames[0].pressures, frames[1].pressures)
    # --no-cache compiles afresh even where JAX_COMPILATION_CACHE_DIR names a cache
    env["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path / "jax-cache")
    args = ["run", "hydrostatic", "--l0", "0.05", "--t-end", "0.01", "--json", "--no-cache"]
    done = subprocess.run(
        [sys.executable, "-m", "jaxmps.app.cli", *args, "--out", str(tmp_path / "third")],
        env=env,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["compile_cache"] is None
    assert not any((tmp_path / "jax-cache").glob("*"))


def test_python_m_jaxmps_exits_with_the_commands_status():
    import subprocess
    import sys

    bad = subprocess.run(
        [sys.executable, "-m", "jaxmps", "run", "hydrostatic", "--set", "rho=0"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 1 or bad.returncode == 2, bad.returncode
    assert "rho" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("where", ["afile", "afile/sub"])
def test_an_output_path_that_is_or_lies_under_a_file_is_refused(tmp_path, capsys, where):
    (tmp_path / "afile").write_text("keep me")
    code = cli.main(["run", "hydrostatic", "--l0", "0.05", "--out", str(tmp_path / where)])
    assert code == 1 and "output directory" in capsys.readouterr().err
    assert (tmp_path / "afile").read_text() == "keep me"
