"""A body near a plane: the exact image solutions (kirchhoff.references), then the BEM with images.

Exact results for a sphere of radius a, centre at distance h from a plane:
the multipole solution of the sphere and its mirror image (kirchhoff.references.sphere_plane)
against Lamb's image-doublet series for motion along the normal (agree to 1e-15), and
against the leading terms +-3/8 (a/h)^3 (normal) and +-3/16 (a/h)^3 (along the plane).

The BEM (bem.boundaries): Richardson over nested sphere meshes of 296 and 1184 panels
against the exact tensor at h = 1.5a, 2a, 4a, rigid and phi = 0: measured within 0.009 %
(the 1184-panel solve alone is 0.42-0.64 % low, the 1/N error of the panels); against
the same problem solved as two bodies in unbounded fluid (the mesh and its mirror image,
bem.multibody, moving as mirror images or opposite): equal to 1e-15.
"""

import numpy as np
import pytest

import hulls
from bem.boundaries import (
    BoundaryError,
    added_mass_bounded,
    boundary_for,
    kept_symmetry,
    parse_plane,
    parse_sweep,
    sweep_bounded,
)
from bem.multibody import added_mass_bodies
from hulls.generators import refine_ellipsoid
from kirchhoff.references import (
    ReferenceRangeError,
    sphere_plane,
    sphere_plane_normal_series,
)

RHO = 1025.0


@pytest.mark.parametrize("kind", ["rigid", "zero"])
@pytest.mark.parametrize("h", [1.05, 1.5, 2.0, 4.0])
def test_multipole_solution_equals_lambs_image_doublet_series(kind, h):
    a = 0.7
    exact = sphere_plane(a, h * a, kind, RHO)
    assert exact.perpendicular == pytest.approx(sphere_plane_normal_series(a, h * a, kind, RHO), rel=1e-13)
    assert exact.unbounded == pytest.approx(2.0 / 3.0 * np.pi * RHO * a**3, rel=1e-15)


@pytest.mark.parametrize("kind, sign", [("rigid", 1.0), ("zero", -1.0)])
def test_leading_image_terms(kind, sign):
    """M_perp/M_inf - 1 = +-3/8 (a/h)^3 (1 + O((a/h)^3)), M_par/M_inf - 1 = +-3/16 (a/h)^3 (1 + O((a/h)^3))."""
    a = 1.0
    for h in (4.0, 10.0, 20.0):
        r = sphere_plane(a, h, kind, RHO)
        eps = (a / h) ** 3
        assert (r.perpendicular / r.unbounded - 1.0) / (sign * 3.0 / 8.0 * eps) == pytest.approx(1.0, abs=2 * eps)
        assert (r.parallel / r.unbounded - 1.0) / (sign * 3.0 / 16.0 * eps) == pytest.approx(1.0, abs=2 * eps)


def test_image_effect_grows_monotonically_towards_the_plane():
    hs = np.array([1.1, 1.3, 1.5, 2.0, 3.0, 5.0])
    for kind, sign in (("rigid", 1.0), ("zero", -1.0)):
        perp = np.array([sphere_plane(1.0, h, kind, RHO).perpendicular for h in hs])
        par = np.array([sphere_plane(1.0, h, kind, RHO).parallel for h in hs])
        assert np.all(sign * np.diff(perp) < 0) and np.all(sign * np.diff(par) < 0)
        assert np.all(sign * (perp - par) > 0)   # the normal motion feels the plane more


def test_reference_range_errors():
    with pytest.raises(ReferenceRangeError, match="cuts the plane"):
        sphere_plane(1.0, 1.0)
    with pytest.raises(ReferenceRangeError, match="'rigid'.*'zero'"):
        sphere_plane(1.0, 2.0, kind="wall")
    with pytest.raises(ReferenceRangeError, match="positive finite length"):
        sphere_plane(-1.0, 2.0)


# -- the BEM with images ---------------------------------------------------------------------

HEIGHTS = (1.5, 2.0, 4.0)


@pytest.fixture(scope="module")
def spheres():
    coarse = hulls.generate("sphere", radius=1.0, panels=300)
    return coarse, refine_ellipsoid(coarse, (1.0, 1.0, 1.0))


@pytest.fixture(scope="module")
def extrapolated_sweeps(spheres):
    """Richardson in 1/N over the nested pair: {kind: (k, 6, 6) tensors at HEIGHTS}."""
    out = {}
    for kind, name, sign in (("rigid", "seabed", -1.0), ("zero", "surface", 1.0)):
        planes = [parse_plane(f"{name}:z={sign * h}") for h in HEIGHTS]
        coarse, fine = (sweep_bounded(m, planes, rho=RHO) for m in spheres)
        out[kind] = (fine.panels * fine.matrices - coarse.panels * coarse.matrices) / (fine.panels - coarse.panels)
        np.testing.assert_allclose(fine.distances, HEIGHTS, rtol=1e-12)
    return out


@pytest.mark.parametrize("kind", ["rigid", "zero"])
def test_bem_sphere_near_a_plane_matches_the_exact_image_solution(kind, extrapolated_sweeps):
    tensors = extrapolated_sweeps[kind]
    for k, h in enumerate(HEIGHTS):
        exact = sphere_plane(1.0, h, kind, RHO)
        M = tensors[k][3:, 3:]
        # the extrapolated 1/N error is 1e-4 of a term (Richardson pair of 296/1184 panels)
        assert M[2, 2] == pytest.approx(exact.perpendicular, rel=3e-4)
        assert M[0, 0] == pytest.approx(exact.parallel, rel=3e-4)
        assert M[1, 1] == pytest.approx(exact.parallel, rel=3e-4)
        np.testing.assert_allclose(tensors[k][:3], 0.0, atol=1e-3 * exact.unbounded)   # no rotation coupling


@pytest.mark.parametrize("kind, name, sign", [("rigid", "seabed", 1.0), ("zero", "surface", -1.0)])
def test_images_equal_the_mirror_body_solved_in_unbounded_fluid(spheres, kind, name, sign):
    """The half-space problem is the two-body problem of the hull and its mirror image moving as its mirror
    image (rigid plane) or opposite to it (phi = 0): same discrete equations, so equal to round-off."""
    mesh = spheres[0]
    z0 = -1.5 if kind == "rigid" else 1.5
    bounded = added_mass_bounded(mesh, f"{name}:z={z0}", rho=RHO, point=(0.1, -0.2, 0.3))
    mirror = mesh.vertices * np.array([1.0, 1.0, -1.0]) + np.array([0.0, 0.0, 2 * z0])
    pair = added_mass_bodies([mesh, (mirror, mesh.faces[:, ::-1])], rho=RHO,
                             points=[(0.1, -0.2, 0.3), (0.1, -0.2, 2 * z0 - 0.3)])
    Q = np.diag([1.0, 1.0, -1.0])
    mirror_twist = np.zeros((6, 6))   # (omega, v) of the image for (omega, v) of the body, eq. 2.18
    mirror_twist[:3, :3] = -Q
    mirror_twist[3:, 3:] = Q
    expected = pair.block(0, 0) + sign * pair.block(0, 1) @ mirror_twist
    np.testing.assert_allclose(bounded.tensor.matrix, 0.5 * (expected + expected.T),
                               atol=1e-12 * np.abs(expected).max())


def test_the_tensor_moves_with_the_body_along_the_plane_but_not_across_it(spheres):
    mesh = spheres[0]
    shift = np.array([0.7, -0.4, 0.0])
    a = added_mass_bounded(mesh, "seabed:z=-1.5", rho=RHO)
    b = added_mass_bounded((mesh.vertices + shift, mesh.faces), "seabed:z=-1.5", rho=RHO, point=shift)
    np.testing.assert_allclose(b.tensor.matrix, a.tensor.matrix, atol=1e-11 * np.abs(a.tensor.matrix).max())
    c = added_mass_bounded((mesh.vertices + [0.0, 0.0, 0.5], mesh.faces), "seabed:z=-1.5", rho=RHO,
                           point=(0.0, 0.0, 0.5))
    assert c.tensor.M[2, 2] < 0.97 * a.tensor.M[2, 2]
    assert "position-dependent" in a.invariance and "translations along the plane" in a.invariance


def test_two_perpendicular_planes_have_three_exact_images_and_a_channel_a_truncated_series(spheres):
    mesh = spheres[0]
    corner = boundary_for(["seabed:z=-1.5", "wall:y=2"], mesh.vertices)
    assert len(corner.images) == 3 and corner.truncation_estimate == 0.0
    assert sorted(im.sign for im in corner.images) == [1.0, 1.0, 1.0]
    ship = boundary_for(["surface:z=1.5", "wall:x=-2"], mesh.vertices)
    assert sorted(im.sign for im in ship.images) == [-1.0, -1.0, 1.0]   # surface image, wall image, both
    loose = boundary_for(["seabed:z=-1.5", "surface:z=1.5"], mesh.vertices, tol=1e-2)
    tight = boundary_for(["seabed:z=-1.5", "surface:z=1.5"], mesh.vertices, tol=1e-4)
    assert len(tight.images) > len(loose.images) >= 2
    assert 0 < tight.truncation_estimate < 1e-4 < loose.truncation_estimate < 1e-2
    signs = {im.word: im.sign for im in tight.images}
    assert signs["seabed"] == 1.0 and signs["surface"] == -1.0 and signs["seabed o surface"] == -1.0


def test_the_truncation_estimate_bounds_the_error_of_the_series(spheres):
    """A narrow channel (two rigid walls 3.2 radii apart, all images of one sign, the slowest series): the
    estimate of the loose series is at least its change to the tight one."""
    mesh = spheres[0]
    planes = ["wall:y=-1.6", "wall:y=1.6"]
    loose = added_mass_bounded(mesh, planes, rho=RHO, tol=3e-2)
    tight = added_mass_bounded(mesh, planes, rho=RHO, tol=1e-3)
    Minf = 2.0 / 3.0 * np.pi * RHO
    change = np.abs(loose.tensor.M - tight.tensor.M).max() / Minf
    assert change > 3e-3   # the far images matter in a narrow channel
    assert change <= loose.boundary.truncation_estimate
    # along the channel every image moves with the body, side by side: each one adds mass
    assert tight.tensor.M[0, 0] > loose.tensor.M[0, 0] > 1.05 * Minf


def test_boundary_errors_name_the_problem(spheres):
    mesh = spheres[0]
    with pytest.raises(BoundaryError, match=r"crosses or touches the seabed.*move the plane"):
        boundary_for(["seabed:z=-0.5"], mesh.vertices)
    with pytest.raises(BoundaryError, match="NAME:AXIS=VALUE"):
        parse_plane("seabed=-12")
    with pytest.raises(BoundaryError, match="Unknown boundary 'floor'"):
        parse_plane("floor:z=-1")
    with pytest.raises(BoundaryError, match="applies to the free surface only"):
        parse_plane("wall:y=2:low")
    with pytest.raises(BoundaryError, match="the nearer one hides the farther"):
        boundary_for(["seabed:z=-2", "seabed:z=-3"], mesh.vertices)
    with pytest.raises(BoundaryError, match="COUNT >= 2"):
        parse_sweep("seabed:z=-1..-5:1")
    with pytest.raises(BoundaryError, match="START..STOP:COUNT"):
        parse_sweep("seabed:z=-1:-5:3")
    assert parse_plane("surface:z=0:low").kind == "rigid" and parse_plane("surface:z=0").kind == "zero"


# -- the command line ---------------------------------------------------------------------------

def run_cli(argv, capsys):
    from pipelines.cli import main

    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_boundary_table_json_and_the_symmetry_it_leaves(tmp_path, capsys):
    import json

    out = tmp_path / "b.json"
    code, text, _ = run_cli(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "300", "--rho", "1000",
                             "--boundary", "seabed:z=-0.8", "--json", out], capsys)
    assert code == 0
    assert "seabed z = -0.8 m (dphi/dn = 0, fluid on the +z side)" in text and "position-dependent" in text
    assert "mirror planes" in text and "z=0" not in text.split("symmetry")[1].split("\n")[0]  # z-mirror broken
    data = json.loads(out.read_text())
    M = np.array(data["M"])
    exact = sphere_plane(0.5, 0.8, "rigid", 1000.0)
    assert M[2, 2] / M[0, 0] == pytest.approx(exact.perpendicular / exact.parallel, rel=3e-3)
    assert data["boundary"]["position_dependent"] is True and data["boundary"]["planes"][0]["kind"] == "rigid"


def test_cli_sweep_feeds_simulate(tmp_path, capsys):
    """kbem added-mass --sweep --json, then kbem simulate with [hull.fluid] sweep: energy kept, drawn down."""
    import json

    table = tmp_path / "sweep.json"
    code, text, _ = run_cli(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "300", "--rho", "1000",
                             "--sweep", "seabed:z=-0.6..-2:6", "--json", table], capsys)
    assert code == 0 and "per position" in text
    # the default --tol gives no estimate for a sweep, and says so instead of ignoring it
    assert "error estimate  none: a sweep solves each position once" in text
    data = json.loads(table.read_text())
    assert data["error_summary"].startswith("no error estimate: a sweep solves each position once")
    np.testing.assert_allclose(data["distances"], np.linspace(0.6, 2.0, 6), rtol=1e-12)
    M33 = np.array(data["matrices"])[:, 5, 5]
    assert np.all(np.diff(M33) < 0)   # the normal added mass falls with the distance
    scenario = tmp_path / "coast.toml"
    scenario.write_text("\n".join([
        "[hull.rigid]", "mass = 523.6", "inertia = [52.36, 52.36, 52.36]",
        "[hull.fluid]", 'sweep = "sweep.json"', "plane = -1.0",
        "[initial]", "position = [0.0, 0.0, 0.0]", "velocity = [1.0, 0.0, 0.0]",
        "[simulation]", "duration = 1.0", "dt = 0.01", ""]))
    npz = tmp_path / "run.npz"
    code, text, _ = run_cli(["simulate", scenario, "--out", npz], capsys)
    assert code == 0 and "configuration-dependent tensor" in text
    run = np.load(npz)
    assert abs(run["energy"][-1] - run["energy"][0]) < 1e-8 * run["energy"][0]
    assert run["poses"][-1, 2, 3] < -1e-4   # drawn towards the seabed below


def test_cli_boundary_errors_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "x.json"
    for extra, message in ((["--boundary", "seabed:z=-0.3"], "crosses or touches the seabed"),
                           (["--sweep", "seabed:z=-1..-2:4", "--rrd", tmp_path / "x.rrd"], "--rrd does not combine"),
                           (["--boundary", "seabed:z=-1", "--method", "fmm"], "dense LU"),
                           (["--sweep", "seabed:z=-1..-2"], "START..STOP:COUNT"),
                           (["--bodies", "separate"], "several closed parts"),
                           (["--sweep", "seabed:z=-1..-2:4", "--bodies", "separate"], "does not combine")):
        code, _, err = run_cli(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", *extra,
                                "--json", out], capsys)
        assert code == 2 and message in err
        assert not out.exists()


def test_the_symmetry_a_boundary_leaves():
    """A seabed below a D2h ellipsoid keeps the two mirrors perpendicular to it (C2v); a wall beside as well keeps
    one mirror (Cs); a body of revolution about z over the seabed keeps its axial symmetry."""
    from hulls.symmetry import detect_symmetry

    ell = hulls.generate("ellipsoid", axes=(3.0, 1.0, 0.5), panels=400)
    group = detect_symmetry(ell.vertices, ell.faces)
    assert group.order == 8
    seabed = boundary_for(["seabed:z=-2"], ell.vertices)
    kept = kept_symmetry(group, seabed)
    assert kept.name == "C2v" and kept.order == 4
    normals = {tuple(np.abs(n).round(12)) for n in kept.mirror_normals()}
    assert normals == {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)}
    corner = boundary_for(["seabed:z=-2", "wall:y=3"], ell.vertices)
    assert kept_symmetry(group, corner).order == 2
    assert kept_symmetry(group, boundary_for(["wall:x=4", "seabed:z=-2", "wall:y=3"], ell.vertices)) is None


def test_cli_bodies_separate_on_a_two_part_file(tmp_path, capsys):
    """Two spheres in one STL: each part a body, the 12 x 12 with named blocks, about each part's centroid."""
    import json

    import trimesh

    from kirchhoff.references import two_spheres

    a = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    b = trimesh.creation.icosphere(subdivisions=2, radius=0.6)
    b.apply_translation([0.0, 0.0, 3.0])
    path = tmp_path / "two.stl"
    trimesh.util.concatenate([a, b]).export(path)
    out = tmp_path / "two.json"
    code, text, _ = run_cli(["added-mass", path, "--bodies", "separate", "--point", "centroid", "--rho", "1000",
                             "--json", out], capsys)
    assert code == 0 and "2 bodies moving independently" in text and "coupling" in text
    data = json.loads(out.read_text())
    assert set(data["blocks"]) == {"part 1|part 1", "part 1|part 2", "part 2|part 1", "part 2|part 2"}
    T = np.array(data["matrix"])
    np.testing.assert_allclose(T, T.T, atol=1e-12 * np.abs(T).max())
    np.testing.assert_allclose(data["bodies"][1]["point"], [0.0, 0.0, 3.0], atol=1e-2)
    exact = two_spheres(1.0, 0.6, 3.0, 1000.0)
    # 320 panels per sphere: the 1/N error of the inscribed icosphere, about 5 % on the coupling
    assert np.array(data["blocks"]["part 1|part 2"])[5, 5] == pytest.approx(exact.axial[0, 1], rel=0.08)
    assert np.array(data["blocks"]["part 1|part 2"])[3, 3] == pytest.approx(exact.transverse[0, 1], rel=0.08)


def test_cli_boundary_gets_the_error_estimate_of_tol_and_it_brackets_the_exact_image_solution(tmp_path, capsys):
    """--tol (default 2 %) beside a boundary: every level of the ladder is solved beside the same plane, and the
    estimate of each translational term covers its true error against the exact sphere-plane solution."""
    import json

    out = tmp_path / "b.json"
    code, text, err = run_cli(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "300", "--rho", "1000",
                               "--boundary", "surface:z=0.8", "--json", out], capsys)
    assert code == 0, err
    assert "error estimate  estimated error <= " in text and "tolerance 2 % reached" in text
    data = json.loads(out.read_text())
    levels = data["convergence"]["levels_panels"]
    assert len(levels) == 3 and levels[-1] == 16 * levels[0]
    exact = sphere_plane(0.5, 0.8, "zero", 1000.0)
    true = np.abs(np.diag(np.array(data["M"])) - [exact.parallel, exact.parallel, exact.perpendicular])
    estimate = np.diag(np.array(data["error_estimate"]))[3:]
    assert np.all(true <= estimate) and np.all(estimate <= 5.0 * true), (true, estimate)
