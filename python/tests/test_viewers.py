"""mdca output in the tools users already have, each read back against the HDF5 file:

* the XDMF sidecars in VTK's vtkXdmfReader (what ParaView and VisIt use): point and frame
  counts, times, positions, velocities, the stress tensor in VTK's component order, probes;
* a file written with `output.mdanalysis_compat` in MDAnalysis: frames, units, box, energies;
* the reader API `mdca_tools.open`;
* the H5MD 1.1 layout (mdca_tools.h5md_check), which must also reject a broken file.

Needs the release binary (MDCA_BIN, set by `cargo test --release`), vtk and MDAnalysis
(`scripts/install-deps --python` puts them in the repository's .venv).
"""

import os
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

import mdca_tools
from mdca_tools import h5md_check

REPO = Path(__file__).resolve().parents[2]
MDCA = Path(os.environ.get("MDCA_BIN", REPO / "target" / "release" / "mdca"))


def mdca(*args):
    if not MDCA.exists():
        if "MDCA_BIN" in os.environ:
            pytest.fail(f"MDCA_BIN={MDCA} does not exist")
        pytest.skip(f"mdca binary not found at {MDCA}: run `cargo build --release` or set MDCA_BIN")
    p = subprocess.run([str(MDCA), *map(str, args)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("viewers")
    probes = d / "probes.h5"
    mdca("run", REPO / "scenarios/quick_probes.toml", "-o", probes, "--quiet")
    plain = d / "quick.h5"
    mdca("run", REPO / "scenarios/quick.toml", "-o", plain, "--quiet")
    compat = d / "compat.h5"
    mdca("run", REPO / "scenarios/quick.toml", "-o", compat, "--quiet", "--set", "output.mdanalysis_compat=true")
    return {"probes": probes, "plain": plain, "compat": compat}


def vtk_reader(path):
    import vtk

    r = vtk.vtkXdmfReader()
    r.SetFileName(str(path))
    r.UpdateInformation()
    times = r.GetOutputInformation(0).Get(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS())
    return vtk, r, list(times or [])


def vtk_array(a):
    from vtk.util.numpy_support import vtk_to_numpy

    return vtk_to_numpy(a)


def test_xdmf_sidecar_opens_in_vtk(runs):
    h5 = runs["probes"]
    xdmf = h5.with_suffix(".xdmf")
    assert xdmf.exists(), "the run wrote no run.xdmf"
    vtk, r, times = vtk_reader(xdmf)
    with h5py.File(h5) as f:
        g = f["particles/automata"]
        t_h5 = g["position/time"][()]
        n = g["id"].shape[0]
        assert len(times) == len(t_h5) == 17
        np.testing.assert_allclose(times, t_h5, rtol=1e-15, atol=0)
        k = 9
        r.UpdateTimeStep(times[k])
        grid = r.GetOutputDataObject(0)
        assert grid.GetNumberOfPoints() == n
        assert grid.GetNumberOfCells() == n
        points = vtk_array(grid.GetPoints().GetData())
        np.testing.assert_array_equal(points, g["position/value"][k])
        pd = grid.GetPointData()
        np.testing.assert_array_equal(vtk_array(pd.GetArray("velocity")), g["velocity/value"][k])
        np.testing.assert_array_equal(vtk_array(pd.GetArray("id")), g["id"][()])
        # The stress as VTK's full tensor, row by row, from the stored xx yy zz xy xz yz.
        s = g["stress/value"][k]
        full = np.stack(
            [s[:, 0], s[:, 3], s[:, 4], s[:, 3], s[:, 1], s[:, 5], s[:, 4], s[:, 5], s[:, 2]], axis=1
        )
        stress = vtk_array(pd.GetArray("stress"))
        assert stress.shape == (n, 9)
        assert np.abs(s[:, 3:]).max() > 0, "no shear stress to tell the components apart"
        np.testing.assert_array_equal(stress, full)
        for name in ("angular_velocity", "displacement", "rotation"):
            np.testing.assert_array_equal(vtk_array(pd.GetArray(name)), g[f"{name}/value"][k])


def test_probe_sidecar_opens_in_vtk(runs):
    h5 = runs["probes"]
    vtk, r, times = vtk_reader(h5.with_suffix(".probes.xdmf"))
    with h5py.File(h5) as f:
        plane = f["observables/plane_y0"]
        t = plane["velocity/time"][()]
        k = 7
        r.UpdateTimeStep(t[k])
        out = r.GetOutputDataObject(0)
        blocks = {out.GetMetaData(i).Get(vtk.vtkCompositeDataSet.NAME()): out.GetBlock(i) for i in range(out.GetNumberOfBlocks())}
        assert set(blocks) == {"axis", "plane_y0", "surface", "surface_line"}, set(blocks)
        grid = blocks["plane_y0"]
        assert grid.GetNumberOfPoints() == plane["automaton"].shape[0] == 576
        np.testing.assert_array_equal(vtk_array(grid.GetPoints().GetData()), plane["initial_position"][()])
        np.testing.assert_array_equal(vtk_array(grid.GetPointData().GetArray("velocity")), plane["velocity/value"][k])
        np.testing.assert_array_equal(vtk_array(grid.GetPointData().GetArray("automaton")), plane["automaton"][()])


def test_mdca_xdmf_writes_the_same_sidecar_again(runs, tmp_path):
    h5 = tmp_path / "moved.h5"
    shutil.copy(runs["probes"], h5)
    mdca("xdmf", h5)
    written = h5.with_suffix(".xdmf").read_text()
    original = runs["probes"].with_suffix(".xdmf").read_text()
    assert written == original.replace("probes.h5:", "moved.h5:")
    assert "moved.h5:/particles/automata/position/value" in written


def test_mdanalysis_reads_a_compat_file(runs):
    import MDAnalysis as mda

    h5 = runs["compat"]
    with h5py.File(h5) as f:
        g = f["particles/automata"]
        n = g["id"].shape[0]
        u = mda.Universe.empty(n, trajectory=False)
        u.load_new(str(h5), format="H5MD")
        traj = u.trajectory
        assert traj.n_frames == g["position/value"].shape[0] == 17
        assert traj.units["length"] == "nm" and traj.units["time"] == "s"
        k = 11
        ts = traj[k]
        # MDAnalysis converts to its units, Angstrom and ps, in float32: two roundings, each
        # within half a float32 spacing.
        f32 = np.finfo(np.float32).eps
        np.testing.assert_allclose(ts.positions, g["position/value"][k] * 10.0, rtol=f32)
        np.testing.assert_allclose(ts.time, g["position/time"][k] * 1e12, rtol=1e-12)
        edges = np.asarray(g["box/edges/value"][k]) * 10.0
        np.testing.assert_allclose(ts.dimensions[:3], edges, rtol=f32)
        np.testing.assert_allclose(ts.velocities, g["velocity/value"][k] * 0.01, rtol=f32)
        assert ts.data["kinetic_energy"] == f["observables/kinetic_energy/value"][k]
        assert ts.data["total_energy"] == f["observables/total_energy/value"][k]
        assert f["observables/kinetic_energy/value"][k] > 0


def test_reader_api(runs):
    with mdca_tools.open(runs["probes"]) as run, h5py.File(runs["probes"]) as f:
        assert run.n_automata == 13824 and len(run.times) == 17
        assert run.status == "completed"
        frame = run.frame_at(run.times[5] + 1e-12)
        assert frame.index == 5 and frame.step == f["particles/automata/position/step"][5]
        v = frame["velocity"]
        assert v.unit == "m s-1"
        np.testing.assert_array_equal(v.value, f["particles/automata/velocity/value"][5])
        assert frame.stress.unit == "Pa"
        assert set(run.probes) == {"axis", "plane_y0", "surface", "surface_line"}
        assert {"boundary_z_min", "boundary_x_max"} <= set(run.diagrams)
        plane = run.probes["plane_y0"]
        assert plane["displacement"].unit == "m" and plane["displacement"].value.shape == (17, 576, 3)
        assert plane.fixed["initial_position"].unit == "m"
        e = run.observables["kinetic_energy"]
        assert e.unit == "J" and e.value.shape == (17,)
        np.testing.assert_array_equal(e.time, run.times)
        with pytest.raises(KeyError, match="no field"):
            frame["force"]
    # The nanometres of the MDAnalysis mode come back in metres.
    with mdca_tools.open(runs["compat"]) as compat, mdca_tools.open(runs["plain"]) as plain:
        a, b = compat.frame(-1)["position"], plain.frame(-1)["position"]
        assert a.unit == b.unit == "m"
        np.testing.assert_allclose(a.value, b.value, rtol=1e-15)
        assert compat.initial_position.unit == "m"


def test_files_conform_to_h5md(runs, tmp_path):
    assert h5md_check.check(runs["probes"]) == []
    assert h5md_check.check(runs["plain"]) == []
    assert h5md_check.check(runs["compat"], mdanalysis=True) == []
    # The checker fails on what H5MD forbids.
    broken = tmp_path / "broken.h5"
    shutil.copy(runs["plain"], broken)
    with h5py.File(broken, "r+") as f:
        f["connectivity/bonds"].attrs["particles_group"] = "/particles/automata"
        f["h5md/creator"].attrs["name"] = "mdca"  # a variable-length string
        del f["particles/automata/velocity/step"]
    problems = "\n".join(h5md_check.check(broken))
    assert "/connectivity/bonds@particles_group: not an object reference" in problems
    assert "/h5md/creator@name: a variable-length string" in problems
    assert "/particles/automata/velocity: a time-dependent element needs value and step" in problems
