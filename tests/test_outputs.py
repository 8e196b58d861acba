"""ParaView sidecar, animation and plot commands on a tiny result."""

import pathlib
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
from PIL import Image

from jaxmps.app import casefile, cli
from jaxmps.driver import io


@pytest.fixture
def tiny_result(tiny_case, tmp_path):
    """A 3-frame run of the tiny case through the CLI; returns its directory."""
    out = tmp_path / "run"
    assert cli.main(["run", str(tiny_case(t_end=0.008)), "--out", str(out), "--quiet"]) == 0
    return out


def test_xdmf_sidecar_references_the_hdf5_datasets(tiny_result):
    root = ET.parse(tiny_result / "result.xmf").getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    collection = root.find("Domain/Grid")
    assert collection.get("CollectionType") == "Temporal"
    grids = collection.findall("Grid")
    with h5py.File(tiny_result / "result.h5", "r") as f:
        assert len(grids) == f["frames/time"].shape[0] == 3
        np.testing.assert_array_equal(
            [float(g.find("Time").get("Value")) for g in grids], f["frames/time"][...]
        )
        n = f["particles/kind"].shape[0]
        for k, grid in enumerate(grids):
            assert grid.find("Topology").get("NumberOfElements") == str(n)
            assert grid.find("Geometry").get("GeometryType") == "XY"
            names = {a.get("Name") for a in grid.findall("Attribute")}
            assert names == {"pressure", "velocity", "kind"}
            for item in grid.iter("DataItem"):
                if item.get("Format") != "HDF":
                    continue
                file, dataset = item.text.split(":")
                assert file == "result.h5" and dataset in f
                dims = tuple(int(d) for d in item.get("Dimensions").split())
                assert dims == f[dataset].shape, dataset
            for slab in grid.iter("DataItem"):
                if slab.get("ItemType") != "HyperSlab":
                    continue
                select, data = slab.findall("DataItem")
                rank = len(data.get("Dimensions").split())
                start, stride, count = np.array(select.text.split(), int).reshape(3, rank)
                shape = np.array(data.get("Dimensions").split(), int)
                assert start[0] == k and (start + stride * (count - 1) < shape).all()
                out = np.array(slab.get("Dimensions").split(), int)
                assert count.prod() == out.prod() and tuple(out) == tuple(count[1:])


def test_animate_writes_a_gif_of_every_frame(tiny_result, tmp_path):
    path = tmp_path / "movie.gif"
    assert cli.main(["animate", str(tiny_result), "--out", str(path), "--fps", "5"]) == 0
    assert path.stat().st_size > 0
    assert Image.open(path).n_frames == 3
    with pytest.raises(SystemExit, match=r"must be a \.mp4 or \.gif"):
        cli.main(["animate", str(tiny_result), "--out", str(tmp_path / "movie.avi")])


def test_plot_overlays_the_case_experiment(tiny_result, tmp_path):
    out = tmp_path / "figures"
    assert cli.main(["plot", str(tiny_result / "result.h5"), "--out", str(out)]) == 0
    for name in ("snapshots.png", "probes.png", "diagnostics.png"):
        assert (out / name).stat().st_size > 1000
    case = casefile.loads_case(io.load(tiny_result / "result.h5").case)
    refs, problems = casefile.experiment_references(case)
    assert not problems
    t, v, label = refs["p_bottom"]
    np.testing.assert_allclose(t, [0.0, 0.02])  # time_scale = 2
    np.testing.assert_allclose(v, [500.0, 1000.0])  # value_scale = 1000
    assert label == "a record" and pathlib.Path(case.experiment[0]["file"]).is_absolute()
