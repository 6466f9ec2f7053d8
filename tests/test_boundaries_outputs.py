"""The outputs of a solve beside planes: NPZ, rerun recording and simulator export (pipelines, bem.boundaries).

Physics, not strings where it can be: the flow rebuilt from the NPZ satisfies the plane's condition
(dphi/dn = 0 on a seabed, phi = 0 on the high-frequency surface) and the potentials reproduce the
tensor; the exported tensor read back equals the computed one; the recording holds the plane where it is.
"""

import json

import numpy as np
import pytest

import hulls
from bem.boundaries import Boundary, BoundedFlowField, added_mass_bounded
from bem.field import neumann_data
from pipelines import simulators
from pipelines.cli import main
from kirchhoff.references import sphere_plane
from pipelines.viz_rerun import SolvedHull, record_added_mass
from test_viz import read_rrd

RHO = 1000.0


def run_cli(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def near_seabed():
    hull = hulls.generate("sphere", radius=0.5, panels=300)
    return hull, added_mass_bounded(hull, "seabed:z=-0.8", rho=RHO)


@pytest.mark.parametrize("spec, kind", [("seabed:z=-0.8", "rigid"), ("surface:z=0.8", "zero")])
def test_the_flow_with_images_meets_the_plane_condition(spec, kind):
    """On a rigid plane the normal velocity vanishes, on a phi = 0 plane the potential, while the body's own
    flow alone does neither (it is the images that carry the condition)."""
    hull = hulls.generate("sphere", radius=0.5, panels=200)
    bounded = added_mass_bounded(hull, spec, rho=RHO)
    r = bounded.result
    nd = neumann_data(hull.vertices, hull.faces, r.point)
    flow = BoundedFlowField(hull.vertices, hull.faces, r.potentials, nd, bounded.boundary)
    z = -0.8 if kind == "rigid" else 0.8
    pts = np.array([[x, y, z] for x in np.linspace(-1.5, 1.5, 7) for y in (0.0, 0.4)])
    vel, phi = flow.velocity(pts), flow.potential(pts)   # (P, 6, 3), (P, 6)
    own_vel, own_phi = flow.body.velocity(pts), flow.body.potential(pts)
    if kind == "rigid":
        assert np.abs(vel[..., 2]).max() < 1e-12 * np.abs(vel).max()
        assert np.abs(own_vel[..., 2]).max() > 0.05 * np.abs(own_vel).max()
    else:
        assert np.abs(phi).max() < 1e-12 * np.abs(own_phi).max()
        assert np.abs(own_phi[:, 5]).max() > 0.02


def test_cli_boundary_writes_npz_json_and_export_of_the_bounded_tensor(tmp_path, capsys):
    npz, js, sdf = tmp_path / "s.npz", tmp_path / "s.json", tmp_path / "s.sdf"
    code, text, err = run_cli(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "300", "--rho", RHO,
                               "--boundary", "seabed:z=-0.8", "--json", js, "--npz", npz, "--export", "gazebo",
                               "--export-out", sdf, "--export-point", "0.1,0,0"], capsys)
    assert code == 0, err
    data = json.loads(js.read_text())
    plane = data["boundary"]["planes"][0]
    assert plane["clearance_m"] == pytest.approx(0.3, abs=1e-9) and data["boundary"]["position_dependent"]
    # the NPZ: the bounded solve's potentials (they give the tensor) and the boundary it was solved beside
    arrays = dict(np.load(npz))
    solved = SolvedHull.from_arrays(arrays)
    assert isinstance(solved.boundary, Boundary) and len(solved.boundary.images) == 1
    raw = -RHO * np.einsum("ki,kj,k->ij", arrays["potentials"], arrays["neumann"], arrays["areas"])
    np.testing.assert_allclose(raw, data["raw_matrix"], rtol=1e-12, atol=1e-12 * np.abs(raw).max())
    exact = sphere_plane(0.5, 0.8, "rigid", RHO)    # the image series: the seabed raises M_zz more than M_xx
    M = np.array(data["M"])
    assert M[2, 2] / M[0, 0] == pytest.approx(exact.perpendicular / exact.parallel, rel=3e-3)
    # the export: the bounded tensor moved to the export point by eq. 2.17, read back from the SDF
    sdf_text = sdf.read_text()
    from kirchhoff.inertia import SpatialInertia

    expected = SpatialInertia(np.array(data["matrix"]), data["point"], RHO).about([0.1, 0.0, 0.0]).marine()
    back = simulators.fluid_added_mass_from_sdf(sdf_text)
    np.testing.assert_allclose(back, 0.5 * (expected + expected.T), rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    assert "valid only at this position: seabed z = -0.8 m" in sdf_text
    assert "the exported point is 0.8 m from it, the hull's nearest point 0.3 m" in sdf_text
    assert "unbounded" not in sdf_text


def test_kbem_export_of_a_bounded_json_and_the_free_surface_limits(near_seabed, tmp_path):
    """kbem export reads the boundary of the JSON; WAMIT gets only the frequency limit the surface stands for."""
    from pipelines.report import added_mass_json

    hull, bounded = near_seabed
    data = added_mass_json(bounded.result, hull)
    data["boundary"] = bounded.boundary.as_dict(hull.vertices)
    for planes, periods in (([], {-1.0, 0.0}), (["surface (phi = 0, high frequency)"], {0.0}),
                            (["surface (rigid lid, low frequency)"], {-1.0})):
        d = json.loads(json.dumps(data))
        for name in planes:
            d["boundary"]["planes"].append({"name": name, "kind": "zero" if "phi" in name else "rigid",
                                            "normal": [0, 0, -1], "offset": -2.0})
        path = tmp_path / "r.json"
        path.write_text(json.dumps(d))
        prep = simulators.prepare(simulators.load_source(path), "wamit")
        table = simulators.read_wamit_1(simulators.wamit_1(prep), RHO)
        assert set(table) == periods
        for A in table.values():
            np.testing.assert_allclose(A, prep.marine, rtol=1e-12, atol=1e-12 * np.abs(prep.marine).max())
        ds = simulators.capytaine_dataset(simulators.prepare(simulators.load_source(path), "capytaine-netcdf"))
        assert float(ds["omega"][0]) == (0.0 if periods == {-1.0} else np.inf)
        if planes:   # a surface 2 m above the origin and the seabed at -0.8 m: 2.8 m deep water
            assert float(ds["free_surface"]) == 2.0 and float(ds["water_depth"]) == pytest.approx(2.8)
        assert "valid only at this position" in ds.attrs["provenance"]
    bad = json.loads(json.dumps(data))
    bad["boundary"]["planes"][0]["normal"] = [0, 1]
    path.write_text(json.dumps(bad))
    with pytest.raises(simulators.SimulatorExportError, match="'boundary' is not the planes"):
        simulators.load_source(path)


def test_the_recording_draws_the_plane_and_keeps_the_flow_in_the_fluid(near_seabed, tmp_path):
    hull, bounded = near_seabed
    path = record_added_mass(bounded.result, hull, tmp_path / "b.rrd", boundary=bounded.boundary, grid=12,
                             n_streamlines=9, steps=60)
    rows = read_rrd(path)
    (corners,) = [p for p in rows["/motion/boundary/0_seabed"]["Mesh3D:vertex_positions"] if p is not None]
    corners = np.array(corners)
    np.testing.assert_allclose(corners[:, 2], -0.8, atol=1e-6)
    assert np.ptp(corners[:, 0]) >= 2.0 * np.ptp(hull.vertices[:, 0])   # wider than the hull
    assert "seabed z = -0.8 m" in rows["/motion/boundary/0_seabed/label"]["Points3D:labels"][0][0]
    (origins,) = [p for p in rows["/motion/velocity"]["Arrows3D:origins"] if p is not None]
    assert np.array(origins)[:, 2].min() > -0.8
    strips = [s for s in rows["/motion/streamlines"]["LineStrips3D:strips"] if s is not None][0]
    assert min(np.array(s)[:, 2].min() for s in strips) > -0.8


def test_outputs_that_do_not_combine_and_the_input_guard(tmp_path, capsys):
    mesh = tmp_path / "ball.stl"
    import trimesh

    trimesh.creation.icosphere(subdivisions=2, radius=0.5).export(mesh)
    for extra, message in ((["--sweep", "seabed:z=-1..-2:4", "--rrd", tmp_path / "x.rrd"], "one tensor per position"),
                           (["--sweep", "seabed:z=-1..-2:4", "--export", "mss"], "--export does not combine"),
                           (["--sweep", "seabed:z=-1..-2:4", "--extrapolate"], "--extrapolate does not combine"),
                           (["--boundary", "seabed:z=-1", "--npz", mesh], "it is an input of this run")):
        code, _, err = run_cli(["added-mass", mesh, *extra], capsys)
        assert code == 2 and message in err, err
    assert not (tmp_path / "x.rrd").exists() and mesh.stat().st_size > 0


@pytest.mark.parametrize("spec, kind, h", [("seabed:z=-1.1", "rigid", 1.1), ("surface:z=1.1", "zero", 1.1)])
def test_cli_extrapolate_beside_a_plane_against_the_exact_image_solution(spec, kind, h, tmp_path, capsys):
    """--extrapolate with --boundary: the nested sphere pair 296 / 1184 panels, both beside the plane, Richardson
    in 1/N. Measured at clearance 0.1 a (a third of the coarse panels' edge): the 1184-panel solve is 0.3-0.9 %
    low, the extrapolated tensor within 0.03 % of the exact one (the panels' errors 3.44 / 0.88 / 0.22 % at
    296 / 1184 / 4736 panels fall as 1/N: the pair is in its asymptotic range)."""
    out = tmp_path / "e.json"
    code, text, err = run_cli(["added-mass", "--hull", "sphere", "--radius", "1", "--panels", "1200", "--rho", RHO,
                               "--boundary", spec, "--extrapolate", "--json", out], capsys)
    assert code == 0, err
    assert "Richardson-extrapolated from 1184 and 296 panels" in text and "bounded by the plane" in text
    data = json.loads(out.read_text())
    exact = sphere_plane(1.0, h, kind, RHO)
    M, fine = np.array(data["M"]), np.array(data["extrapolated"]["fine_matrix"])[3:, 3:]
    for got, want in ((M[2, 2], exact.perpendicular), (M[0, 0], exact.parallel), (M[1, 1], exact.parallel)):
        assert got == pytest.approx(want, rel=1e-3)
    assert abs(fine[2, 2] / exact.perpendicular - 1) > 2e-3   # the fine solve alone is not that close
    assert data["boundary"]["planes"][0]["kind"] == kind


def test_a_boundary_made_for_one_mesh_refuses_a_mesh_that_reaches_the_plane():
    small = hulls.generate("sphere", radius=0.5, panels=200)
    from bem.boundaries import BoundaryError, boundary_for

    boundary = boundary_for(["seabed:z=-0.6"], small.vertices)
    with pytest.raises(BoundaryError, match="reaches the seabed plane .* move the plane away"):
        added_mass_bounded(hulls.generate("sphere", radius=0.7, panels=200), boundary)


def test_cli_bodies_separate_on_two_files_names_the_bodies_by_their_files(tmp_path, capsys):
    """kbem added-mass big.stl small.stl --bodies separate: each file a body; Lamb's coupling of two spheres."""
    import trimesh

    from kirchhoff.references import two_spheres

    big, small = tmp_path / "big.stl", tmp_path / "small.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=1.0).export(big)
    b = trimesh.creation.icosphere(subdivisions=2, radius=0.6)
    b.apply_translation([0.0, 0.0, 3.0])
    b.export(small)
    out = tmp_path / "pair.json"
    code, text, err = run_cli(["added-mass", big, small, "--bodies", "separate", "--point", "centroid", "--rho", RHO,
                               "--json", out], capsys)
    assert code == 0, err
    assert "2 files: 2 bodies moving independently (big, small)" in text
    data = json.loads(out.read_text())
    assert set(data["blocks"]) == {"big|big", "big|small", "small|big", "small|small"}
    assert [b["file"] for b in data["bodies"]] == [str(big), str(small)]
    T = np.array(data["matrix"])
    np.testing.assert_allclose(T, T.T, atol=1e-12 * np.abs(T).max())
    assert np.linalg.eigvalsh(0.5 * (T + T.T)).min() > -1e-9 * np.abs(T).max()
    exact = two_spheres(1.0, 0.6, 3.0, RHO)
    # 320 panels per sphere: the 1/N error of the inscribed icosphere, about 5 % on the coupling
    coupling = np.array(data["blocks"]["big|small"])
    assert coupling[5, 5] == pytest.approx(exact.axial[0, 1], rel=0.08)
    assert coupling[3, 3] == pytest.approx(exact.transverse[0, 1], rel=0.08)
    np.testing.assert_allclose(data["blocks"]["small|big"], coupling.T, atol=1e-12 * np.abs(T).max())
    # two files without --bodies separate, and two bodies of one name, are refused before any solve
    (tmp_path / "other").mkdir()
    twin = tmp_path / "other" / "big.stl"
    twin.write_bytes(small.read_bytes())
    for argv, message in (([big, small], "add --bodies separate"),
                          ([big, twin, "--bodies", "separate"], "big is given twice"),
                          ([big, small, "--bodies", "separate", "--json", small], "it is an input of this run")):
        code, _, err = run_cli(["added-mass", *argv], capsys)
        assert code == 2 and message in err, err
    assert small.stat().st_size > 0
