"""Restart: a run interrupted on purpose and resumed equals an uninterrupted one, frame for
frame; Ctrl-C leaves a clean file that says how to resume."""

import h5py
import numpy as np
import pytest

import jaxmps
from jaxmps.app import casefile, cli
from jaxmps.driver import io


def interrupt_at_frame(monkeypatch, k: int) -> None:
    """Raise KeyboardInterrupt when the k-th frame is about to be written: the chunk's
    diagnostics and probes are already in the file, its frame is not (the worst moment)."""
    original = io.Writer.frame
    calls = {"n": 0}

    def frame(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == k:
            raise KeyboardInterrupt
        return original(self, *args, **kwargs)

    monkeypatch.setattr(io.Writer, "frame", frame)


def test_interrupted_run_resumes_to_an_identical_file(tiny_case, tmp_path, monkeypatch, capsys):
    case = str(tiny_case())
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert cli.main(["run", case, "--out", str(full), "--quiet"]) == 0

    with monkeypatch.context() as m:
        interrupt_at_frame(m, 4)
        assert cli.main(["run", case, "--out", str(cut), "--quiet"]) == 130
    err = capsys.readouterr().err
    assert f"jaxmps run --resume {cut}" in err and "3 frames" in err
    with h5py.File(cut / "result.h5", "r") as f:  # closed cleanly, readable, says why
        assert f.attrs["status"] == "interrupted" and f.attrs["frames"] == 3
        assert f["diagnostics/time"].shape[0] == 6  # one chunk past the last frame

    assert cli.main(["run", "--resume", str(cut), "--quiet"]) == 0
    a, b = io.load(full / "result.h5"), io.load(cut / "result.h5")
    assert b.status == "complete" and len(a.times) == len(b.times) == 6
    for name in ("times", "steps", "positions", "velocities", "pressures"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.diagnostics.keys() == b.diagnostics.keys()
    for name in a.diagnostics:
        assert np.array_equal(a.diagnostics[name], b.diagnostics[name]), name
    for name in a.probes:
        assert np.array_equal(a.probes[name]["value"], b.probes[name]["value"]), name
        assert np.array_equal(a.probes[name]["time"], b.probes[name]["time"]), name
    np.testing.assert_array_equal(b.steps, 2 * np.arange(6))


def test_resume_with_another_scene_is_refused(tiny_case, tmp_path):
    out = tmp_path / "run"
    assert cli.main(["run", str(tiny_case()), "--out", str(out), "--quiet"]) == 0
    other = casefile.load_case(tiny_case())
    other.config["collision"] = False
    with pytest.raises(ValueError, match="different scene configuration"):
        jaxmps.simulate(casefile.build_scene(other), 0.02, out=out, resume=True, progress=False)
    with pytest.raises(SystemExit, match="leave out --l0"):
        cli.main(["run", "--resume", str(out), "--l0", "0.01"])
    with pytest.raises(SystemExit, match="nothing to resume"):
        cli.main(["run", "--resume", str(tmp_path / "nowhere")])
