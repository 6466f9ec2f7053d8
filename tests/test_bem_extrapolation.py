"""Richardson extrapolation of the added-mass tensor over two generated meshes (bem.extrapolation)."""

import numpy as np
import pytest

import bem
import hulls
from bem.extrapolation import ExtrapolatedResult, ExtrapolationError, extrapolated_added_mass, richardson
from hulls.generators import refine_ellipsoid
from kirchhoff.lamb import lamb_ellipsoid

RHO = 1025.0


def diagonal_errors(matrix, exact):
    """Relative errors of the diagonal terms that are not zero by symmetry, and their mask."""
    d, e = np.diag(matrix), np.diag(exact)
    mask = np.abs(e) > 1e-9 * np.abs(e).max()
    return (d - e)[mask] / e[mask], mask


@pytest.fixture(scope="module")
def ellipsoid_3_1_05():
    """Nested pair: the 1248-panel ring mesh and its refinement (4992 panels)."""
    axes = (3.0, 1.0, 0.5)
    result = extrapolated_added_mass(lambda n: hulls.ellipsoid(axes, n), 5000, refine=lambda h: refine_ellipsoid(h, axes),
                                     rho=RHO, method="gmres")
    return result, lamb_ellipsoid(axes, RHO).matrix


@pytest.fixture(scope="module")
def spheroid_2_1():
    """Nested pair on the (2, 1, 1) spheroid."""
    result = extrapolated_added_mass(lambda n: hulls.spheroid(2.0, 1.0, n), 5000,
                                     refine=lambda h: refine_ellipsoid(h, (2.0, 1.0, 1.0)), rho=RHO, method="gmres")
    return result, lamb_ellipsoid((2.0, 1.0, 1.0), RHO).matrix


@pytest.fixture(scope="module")
def ellipsoid_independent():
    """Independently generated meshes of 5008 and 1248 panels (no refine)."""
    axes = (3.0, 1.0, 0.5)
    result = extrapolated_added_mass(lambda n: hulls.ellipsoid(axes, n), 5000, rho=RHO, method="gmres")
    return result, lamb_ellipsoid(axes, RHO).matrix


def test_richardson_removes_an_exact_one_over_n_term():
    exact = np.arange(36.0).reshape(6, 6)
    c = np.full((6, 6), 3.0)
    np.testing.assert_allclose(richardson(exact + c / 4000, exact + c / 1000, 4000, 1000), exact, atol=1e-12)


def test_extrapolated_beats_the_fine_mesh_on_the_spheroid(spheroid_2_1):
    result, exact = spheroid_2_1
    assert isinstance(result, ExtrapolatedResult)
    assert result.nested and result.panels_fine == 4 * result.panels_coarse
    fine, mask = diagonal_errors(result.fine.tensor.matrix, exact)
    extrapolated, _ = diagonal_errors(result.matrix, exact)
    # raw: the inscribed ~5000-panel mesh is 0.13-0.32 % low (volume deficit 0.26 %)
    assert np.abs(fine).max() > 2.5e-3
    # the 1/N term removed: the rest is o(1/N), measured 0.009 % at most (J2)
    assert np.abs(extrapolated).max() < 1e-4 * 3
    assert np.all(np.abs(extrapolated) < 0.1 * np.abs(fine))


def test_extrapolated_beats_the_fine_mesh_on_lambs_ellipsoid(ellipsoid_3_1_05):
    result, exact = ellipsoid_3_1_05
    fine, _ = diagonal_errors(result.fine.tensor.matrix, exact)
    extrapolated, _ = diagonal_errors(result.matrix, exact)
    # raw at 4992 panels: J1 -1.0 %, the worst term
    assert np.abs(fine).max() > 8e-3
    # the product target: every diagonal term within 0.1 % (measured: 0.087 % at most, J2)
    assert np.abs(extrapolated).max() < 1e-3
    assert np.abs(extrapolated).max() < 0.15 * np.abs(fine).max()
    # the symmetry projection happened before extrapolating: the zeros of D2h stay zero
    off = result.matrix - np.diag(np.diag(result.matrix))
    assert np.abs(off).max() < 1e-12 * np.abs(result.matrix).max()


def test_independent_meshes_extrapolate_less_cleanly(ellipsoid_independent, ellipsoid_3_1_05):
    result, exact = ellipsoid_independent
    assert result.panels_fine == 5008 and result.panels_coarse == 1248
    extrapolated, _ = diagonal_errors(result.matrix, exact)
    fine, _ = diagonal_errors(result.fine.tensor.matrix, exact)
    # still a gain over the fine mesh (worst 0.96 % -> 0.123 %, M1, whose error constant changes
    # between the two ring layouts: raw +0.077 % at 1248, -0.073 % at 5008 panels)
    assert np.abs(extrapolated).max() < 1.5e-3
    assert np.abs(extrapolated).max() < 0.2 * np.abs(fine).max()
    nested, _ = diagonal_errors(ellipsoid_3_1_05[0].matrix, exact)
    assert np.abs(nested).max() < np.abs(extrapolated).max()


def test_error_estimate_bounds_the_true_error(spheroid_2_1, ellipsoid_3_1_05):
    for result, exact in (spheroid_2_1, ellipsoid_3_1_05):
        mask = np.abs(np.diag(exact)) > 1e-9 * np.abs(np.diag(exact)).max()
        estimate = np.diag(result.error_estimate)[mask]
        true_extrapolated = np.abs(np.diag(result.matrix) - np.diag(exact))[mask]
        true_fine = np.abs(np.diag(result.fine.tensor.matrix) - np.diag(exact))[mask]
        slack = 1e-12 * np.abs(exact).max()
        # it bounds the extrapolated error on every term
        assert np.all(true_extrapolated <= estimate + slack)
        # and the fine error to a factor 2 (equal up to the o(1/N) rest; where the fine error is
        # itself near zero, as M1 of (3, 1, 0.5), the estimate is conservative)
        assert np.all(true_fine <= 2.0 * estimate + slack)
        relative = result.relative_error_estimate[mask]
        np.testing.assert_allclose(relative, estimate / np.abs(np.diag(result.matrix))[mask], rtol=1e-12)


def test_refine_ellipsoid_is_nested_and_on_the_surface():
    axes = (3.0, 1.0, 0.5)
    coarse = hulls.ellipsoid(axes, 500)
    fine = refine_ellipsoid(coarse, axes)
    assert fine.n_panels == 4 * coarse.n_panels
    np.testing.assert_array_equal(fine.vertices[: coarse.n_vertices], coarse.vertices)
    np.testing.assert_allclose(np.sum((fine.vertices / np.array(axes)) ** 2, axis=1), 1.0, atol=1e-12)
    assert fine.quality().max_aspect_ratio < 1.1 * coarse.quality().max_aspect_ratio
    assert coarse.volume < fine.volume < 4.0 / 3.0 * np.pi * np.prod(axes)
    with pytest.raises(ValueError, match="pass the axes the hull was generated with"):
        refine_ellipsoid(coarse, (3.0, 1.0, 0.6))


def test_misuse_raises_with_the_fix():
    sphere = hulls.sphere(1.0, 400)
    with pytest.raises(ExtrapolationError, match="for a fixed mesh use extrapolated_added_mass_of_mesh"):
        extrapolated_added_mass(sphere, 2000)
    with pytest.raises(ExtrapolationError, match="ratio must be a number > 1"):
        extrapolated_added_mass(lambda n: hulls.sphere(1.0, n), 2000, ratio=1.0)
    with pytest.raises(ExtrapolationError, match="Ask for panels >= 800"):
        extrapolated_added_mass(lambda n: hulls.sphere(1.0, n), 600)
    with pytest.raises(ExtrapolationError, match="must return a hulls.Hull"):
        extrapolated_added_mass(lambda n: (sphere.vertices, sphere.faces), 2000)
    with pytest.raises(ExtrapolationError, match="too close to extrapolate"):
        extrapolated_added_mass(lambda n: sphere, 2000)
    with pytest.raises(ExtrapolationError, match="panels must be an integer"):
        extrapolated_added_mass(lambda n: hulls.sphere(1.0, n), 2000.5)
    with pytest.raises(ExtrapolationError, match="refine must be None or a callable"):
        extrapolated_added_mass(lambda n: hulls.sphere(1.0, n), 2000, refine=3)
    with pytest.raises(ExtrapolationError, match="too close to extrapolate"):
        extrapolated_added_mass(lambda n: hulls.sphere(1.0, n), 2000, refine=lambda h: h)
    with pytest.raises(ExtrapolationError, match="panels_fine > panels_coarse"):
        richardson(np.zeros(3), np.zeros(3), 100, 400)
    assert issubclass(ExtrapolationError, ValueError)


# ------------------------------------------------------------------ kbem added-mass --extrapolate
def run_cli(argv, capsys):
    from pipelines.cli import main

    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_extrapolate_table_and_json(tmp_path, capsys):
    import json

    out_json = tmp_path / "e.json"
    code, out, _ = run_cli(["added-mass", "--hull", "spheroid", "--param", "a=2", "--param", "b=1", "--panels", 2000,
                            "--method", "gmres", "--extrapolate", "--json", out_json], capsys)
    assert code == 0
    # the spheroid is extrapolated over a nested pair: coarse 504 panels, fine 4 x 504
    assert "Richardson-extrapolated from 2016 and 504 panels" in out
    assert "error estimate" in out and "coarse 504 panels" in out and "nested refinement" in out
    data = json.loads(out_json.read_text())
    ext = data["extrapolated"]
    assert ext["panels_fine"] == 2016 and ext["panels_coarse"] == 504 and ext["nested"] is True
    exact = np.diag(lamb_ellipsoid((2.0, 1.0, 1.0), RHO).matrix)
    # the JSON matrix is the extrapolated one, closer to Lamb than the fine one
    m, fine = np.diag(np.array(data["matrix"])), np.diag(np.array(ext["fine_matrix"]))
    assert np.abs(m[3:] / exact[3:] - 1).max() < 0.25 * np.abs(fine[3:] / exact[3:] - 1).max()
    np.testing.assert_allclose(np.array(ext["error_estimate"]), np.abs(np.array(ext["fine_matrix"]) - data["matrix"]),
                               atol=1e-9 * np.abs(exact).max())


def test_cli_extrapolate_other_generators_use_independent_meshes(capsys):
    code, out, _ = run_cli(["added-mass", "--hull", "capsule", "--radius", 0.3, "--param", "length=1.5",
                            "--panels", 1200, "--method", "gmres", "--extrapolate"], capsys)
    assert code == 0
    assert "two independent meshes" in out


def test_cli_extrapolate_a_mesh_file_over_its_smooth_refinement(tmp_path, capsys):
    import json

    import trimesh

    axes = (2.0, 1.0, 1.0)
    coarse = hulls.spheroid(2.0, 1.0, 1200)
    path = tmp_path / "hull.stl"
    trimesh.Trimesh(coarse.vertices, coarse.faces, process=False).export(path)
    out_json, out_npz = tmp_path / "e.json", tmp_path / "e.npz"
    code, out, _ = run_cli(["added-mass", path, "--extrapolate", "--json", out_json, "--npz", out_npz], capsys)
    assert code == 0
    n_c = coarse.n_panels
    assert f"Richardson-extrapolated from {4 * n_c} and {n_c} panels" in out
    assert "refined onto its smooth surface (crease angle 60 deg)" in out
    data = json.loads(out_json.read_text())
    assert data["extrapolated"]["nested"] is True and data["panels"] == 4 * n_c
    exact = np.diag(lamb_ellipsoid(axes, RHO).matrix)
    extrapolated = np.abs(np.diag(np.array(data["matrix"]))[1:] / exact[1:] - 1)
    fine = np.abs(np.diag(np.array(data["extrapolated"]["fine_matrix"]))[1:] / exact[1:] - 1)
    # from the mesh alone: at most 0.021 % off Lamb where the fine mesh (4 x 1200 panels) is 0.13-0.35 % off
    assert extrapolated.max() < 1e-3 and np.all(extrapolated < 0.2 * fine)
    # the NPZ holds the fine solve on its own (refined) mesh
    saved = np.load(out_npz)
    assert saved["faces"].shape == (4 * n_c, 3) and saved["potentials"].shape == (4 * n_c, 6)


def test_cli_extrapolate_generated_hull_writes_the_fine_mesh_npz(tmp_path, capsys):
    # the fine mesh of a generated hull is the refined coarse one, not the --panels mesh
    out_npz = tmp_path / "s.npz"
    code, out, err = run_cli(["added-mass", "--hull", "sphere", "--panels", 1000, "--extrapolate", "--npz", out_npz],
                             capsys)
    assert code == 0, err
    saved = np.load(out_npz)
    assert saved["faces"].shape[0] == saved["potentials"].shape[0]


def test_cli_crease_angle_needs_extrapolate_on_a_mesh_file(tmp_path, capsys):
    code, _, err = run_cli(["added-mass", "--hull", "sphere", "--crease-angle", 30, "--tol", "none",
                            "--json", tmp_path / "o.json"], capsys)
    assert code == 2 and "--crease-angle applies to --extrapolate on a mesh file or to the refinements of --tol" in err
    assert not (tmp_path / "o.json").exists()


def test_extrapolated_added_mass_of_mesh_on_the_sphere():
    from bem.extrapolation import extrapolated_added_mass_of_mesh

    sphere = hulls.sphere(1.0, 1280)
    result = extrapolated_added_mass_of_mesh(sphere, rho=RHO)
    exact = lamb_ellipsoid((1.0, 1.0, 1.0), RHO).matrix
    m = np.diag(result.matrix)[3:] / exact[3, 3] - 1
    raw = np.diag(result.coarse.tensor.matrix)[3:] / exact[3, 3] - 1
    # Max's vertex normals are exact on a sphere and the Hermite midpoints are off by
    # L^4 / (128 R^3) only, so the pair is as good as an exactly projected one:
    # 0.5 % raw at 1280 panels, below 0.002 % extrapolated
    assert np.abs(raw).max() > 3e-3
    assert np.abs(m).max() < 2e-5
    assert result.fine_hull.n_panels == 4 * sphere.n_panels and result.coarse_hull is sphere
    with pytest.raises(ExtrapolationError, match="at least 200 are needed"):
        extrapolated_added_mass_of_mesh(hulls.sphere(1.0, 40))
    with pytest.raises(ExtrapolationError, match="expected a hulls.Hull"):
        extrapolated_added_mass_of_mesh((sphere.vertices, sphere.faces))
    with pytest.raises(ExtrapolationError, match="crease_angle_deg must lie strictly between 0 and 180"):
        extrapolated_added_mass_of_mesh(sphere, crease_angle_deg=200)


def test_positive_definite_judges_a_zero_term_against_its_block():
    """The sphere's J is zero; Richardson overshoots it slightly below zero (it falls faster than 1/N),
    ~1e-5 of the block's scale M L^2: still positive definite to what the mesh resolves. A roll term
    negative by 1 % of that scale is not."""
    import dataclasses

    from kirchhoff.inertia import SpatialInertia

    r = extrapolated_added_mass(lambda n: hulls.generate("sphere", panels=n), 1200)
    m = r.tensor.matrix
    assert np.diag(m)[:3].min() < 0.0 and r.positive_definite
    m_max = np.diag(m)[3:].max()
    j_scale = m_max * (m_max / r.tensor.rho) ** (2.0 / 3.0)
    bad = m.copy()
    bad[0, 0] = -0.01 * j_scale
    broken = dataclasses.replace(r, tensor=SpatialInertia(bad, rho=r.tensor.rho))
    assert not broken.positive_definite


@pytest.mark.parametrize("axes, panels", [((3.0, 1.0, 0.5), 1248), ((1.0, 1.0, 0.3), 1256)])
def test_the_estimate_of_a_mesh_files_extrapolation_covers_its_reconstruction(axes, panels):
    """A ring mesh used as a file: its extrapolated tensor is that of the surface reconstructed from its
    vertices, off the ellipsoid by more than the 1/N correction says (measured 0.10x and 0.02x of the true
    error on a term); with the reconstruction's own error added the estimate brackets every term."""
    from bem.convergence import relative_to_blocks
    from bem.extrapolation import extrapolated_added_mass_of_mesh

    result = extrapolated_added_mass_of_mesh(hulls.ellipsoid(axes, panels), rho=RHO)
    exact = lamb_ellipsoid(axes, RHO).matrix
    correction = np.abs(result.fine.tensor.matrix - result.matrix)
    assert result.reconstruction_error is not None and result.reconstruction_time_s > 0.0
    np.testing.assert_allclose(result.error_estimate, correction + result.reconstruction_error, rtol=1e-12)
    true = np.abs(relative_to_blocks(exact, np.abs(result.matrix - exact), RHO))
    alone = np.abs(relative_to_blocks(result.matrix, correction, RHO))
    total = np.abs(relative_to_blocks(result.matrix, result.error_estimate, RHO))
    assert np.any(alone < true)  # the correction alone misses the reconstruction's error
    assert np.all(total >= true)


def test_a_cad_capsule_extrapolates_with_an_estimate_that_covers_its_bulged_cylinder():
    """trimesh's capsule: a straight cylinder of 4 m quads (split along one diagonal, so the panels keep D8,
    not the vertices' D8h) between finely meshed round ends. Passing the coarse mesh's D8h on as a declared
    group stopped the run (SymmetryMismatchError, 4.4 % from its structure); the smooth surface bulges the
    cylinder on the ends' normals (+52 % volume), which the estimate now counts: measured est/true >= 1.8
    against a capsule meshed in rings along its length."""
    import trimesh

    from bem.convergence import relative_to_blocks
    from bem.extrapolation import extrapolated_added_mass_of_mesh
    from hulls.refine import StretchedEdgeWarning

    mesh = trimesh.creation.capsule(height=4.0, radius=0.25, count=[16, 8])  # axis z, 4.5 m long
    cad = hulls.validate_hull(mesh.vertices, mesh.faces, name="cad_capsule")
    with pytest.warns(StretchedEdgeWarning):
        result = extrapolated_added_mass_of_mesh(cad, rho=RHO)
    body = bem.added_mass(hulls.capsule(0.25, 4.5, 4000), rho=RHO)  # axis x: (x, y, z) -> (z, x, y)
    axis_z = [1, 2, 0, 4, 5, 3]
    reference = np.diag(body.matrix)[axis_z]
    true = np.abs(np.diag(result.matrix) / reference - 1.0)
    estimate = np.abs(relative_to_blocks(result.matrix, result.error_estimate, RHO))
    significant = np.abs(reference) > 1e-3 * np.abs(reference).max()
    assert np.all(estimate[significant] >= true[significant])
