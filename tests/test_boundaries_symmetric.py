"""The symmetric solver with the images of a plane boundary against the dense image solve.

A D2h ellipsoid (semi-axes 3, 1, 0.5) beside planes: the subgroup of D2h the boundary keeps
(bem.boundaries.kept_symmetry) is folded with the image rows added before the fold
(bem.symmetric.solve_symmetric(images=...)); the discrete equations are those of the dense
solve with bem.boundaries.image_terms, row for row, so the tensors agree to round-off (1e-8
asserted: the folded GMRES stops at a relative residual of 1e-11). Which elements are kept
follows from the images: g is kept iff it maps every image onto an image of the same sign.
"""

import numpy as np
import pytest

import hulls
from bem.boundaries import (
    BoundaryError,
    added_mass_bounded,
    boundary_for,
    kept_symmetry,
    sweep_bounded,
)
from bem.errors import BemInputError
from bem.panels import Panels
from bem.problem import RadiationProblem
from bem.symmetric import images_invariant, panel_symmetry, solve_symmetric

RHO = 1025.0
POINT = (0.3, -0.2, 0.1)   # off every symmetry element: the rotation columns are moved from the centre


@pytest.fixture(scope="module")
def ellipsoid():
    hull = hulls.generate("ellipsoid", axes=(3.0, 1.0, 0.5), panels=400)
    group = panel_symmetry(Panels.from_mesh(hull.vertices, hull.faces), hull.vertices, hull.faces)
    assert group.name == "D2h"
    return hull, group


_UNBOUNDED = {}


def unbounded(hull):
    """The raw unbounded tensor of the hull about POINT (dense LU), computed once."""
    import bem

    if "raw" not in _UNBOUNDED:
        _UNBOUNDED["raw"] = bem.added_mass(hull, rho=RHO, point=POINT, method="direct", symmetry=None).raw_matrix
    return _UNBOUNDED["raw"]


def unbounded_potentials(hull):
    """The unbounded potentials of the hull about POINT (dense LU)."""
    import bem

    return bem.added_mass(hull, rho=RHO, point=POINT, method="direct", symmetry=None).potentials


def _elements(group):
    """The diagonals of a group of axis-aligned maps, as a set of tuples."""
    assert np.allclose(group.elements, np.einsum("gii->gi", group.elements)[:, :, None] * np.eye(3))
    return {tuple(int(round(x)) for x in np.diag(Q)) for Q in group.elements}


def test_the_kept_subgroup_is_the_one_that_fixes_each_plane(ellipsoid):
    """One plane keeps the maps with R n = n: the mirror of the hull parallel to the plane is broken."""
    hull, group = ellipsoid
    seabed = kept_symmetry(group, boundary_for(["seabed:z=-2"], hull.vertices))
    assert seabed.order == 4 and seabed.name == "C2v"
    assert _elements(seabed) == {(1, 1, 1), (-1, 1, 1), (1, -1, 1), (-1, -1, 1)}   # mirrors x, y; C2 about z
    wall = kept_symmetry(group, boundary_for(["wall:y=3"], hull.vertices))
    assert _elements(wall) == {(1, 1, 1), (-1, 1, 1), (1, 1, -1), (-1, 1, -1)}     # mirrors x, z; C2 about y
    # two parallel planes: the mirror between them is kept only midway and with both planes of one kind
    centred = kept_symmetry(group, boundary_for(["wall:y=-1.5", "wall:y=1.5"], hull.vertices, tol=1e-2))
    assert centred.order == 8
    offset = kept_symmetry(group, boundary_for(["wall:y=-1.5", "wall:y=2"], hull.vertices, tol=1e-2))
    assert _elements(offset) == _elements(wall)
    mixed = kept_symmetry(group, boundary_for(["seabed:z=-1", "surface:z=1"], hull.vertices, tol=1e-2))
    assert _elements(mixed) == _elements(seabed)
    assert kept_symmetry(group, boundary_for(["wall:x=4", "seabed:z=-2", "wall:y=3"], hull.vertices)) is None


def test_a_symmetric_channel_is_truncated_symmetrically(ellipsoid):
    """The image series of a centred channel is cut between distances, never inside a pair of equal distance."""
    hull, group = ellipsoid
    for tol in (3e-2, 1e-2, 3e-3):
        b = boundary_for(["wall:y=-1.5", "wall:y=1.5"], hull.vertices, tol=tol)
        assert np.all(images_invariant(group, b.images, b.radius))
        shifts = sorted(round(float(im.t[1]), 9) for im in b.images)
        assert shifts == sorted(-x for x in shifts)


CASES = [
    (["seabed:z=-1"], 4),                      # rigid plane below
    (["wall:y=1.6"], 4),                       # rigid plane beside
    (["surface:z=0.8"], 4),                    # phi = 0 plane above (opposite sign)
    (["seabed:z=-1", "surface:z=0.9"], 4),     # finite depth: a truncated series of both signs
    (["wall:y=-1.5", "wall:y=1.5"], 8),        # a centred rigid channel keeps all of D2h
]


@pytest.mark.parametrize("planes, order", CASES)
def test_symmetric_with_images_equals_the_dense_image_solve(ellipsoid, planes, order):
    hull, group = ellipsoid
    boundary = boundary_for(planes, hull.vertices, tol=1e-2)
    sym = added_mass_bounded(hull, boundary, rho=RHO, point=POINT)
    dense = added_mass_bounded(hull, boundary, rho=RHO, point=POINT, method="direct")
    assert sym.symmetry is not None and sym.symmetry.order == order
    assert sym.result.method == f"symmetric+images ({len(boundary.images)}):{sym.symmetry.name}"
    assert "the boundary keeps" in sym.result.method_reason
    assert dense.result.method == f"direct+images ({len(boundary.images)})" and dense.symmetry is None
    raw_s, raw_d = sym.result.raw_matrix, dense.result.raw_matrix
    assert np.abs(raw_s - raw_d).max() <= 1e-8 * np.abs(raw_d).max()
    phi_s, phi_d = sym.result.potentials, dense.result.potentials
    assert np.abs(phi_s - phi_d).max() <= 1e-8 * np.abs(phi_d).max()
    # the images matter at these distances: the tensor differs from the unbounded one by more than 1 %
    free = unbounded(hull)
    assert np.abs(raw_s - free).max() > 1e-2 * np.abs(free).max()


def test_the_tensor_has_the_structure_of_the_kept_group_not_of_the_hull(ellipsoid):
    """Above a seabed the heave added mass grows (a rigid image) and the z-mirror is lost: about the centre,
    D2h forbids every rotation-translation coupling D, C2v (mirrors x = 0, y = 0) allows pitch-surge and
    roll-sway; the tensor follows C2v to round-off and has those couplings."""
    import bem

    hull, group = ellipsoid
    bounded = added_mass_bounded(hull, "seabed:z=-0.8", rho=RHO)
    free = bem.added_mass(hull, rho=RHO, symmetry=None)
    m = bounded.tensor.matrix
    assert m[5, 5] > 1.05 * free.tensor.matrix[5, 5]
    kept = bounded.symmetry
    assert np.abs(kept.project(bounded.tensor, via_center=True).matrix - m).max() <= 1e-9 * np.abs(m).max()
    D = bounded.tensor.D
    assert abs(D[1, 0]) > 1e-3 * m[3, 3] and abs(D[0, 1]) > 1e-3 * m[4, 4]   # pitch-surge, roll-sway
    assert np.abs(group.project(bounded.tensor, via_center=True).matrix - m).max() > 1e-3 * np.abs(m).max()


def test_complex_characters_a_screw_beside_a_wall_across_its_axis_keeps_its_rotations():
    """A 3-fold screw (C3 about x, no mirror) beside the wall x = const keeps C3 (complex characters); above a
    seabed (normal across the axis) it keeps nothing and is solved dense."""
    import hulls.generators as gen

    hull = gen.screw_shell(k=3, panels=600)
    wall = f"wall:x={hull.vertices[:, 0].min() - 0.3}"
    sym = added_mass_bounded(hull, wall, rho=RHO, point=POINT)
    dense = added_mass_bounded(hull, wall, rho=RHO, point=POINT, method="direct")
    assert sym.result.method == "symmetric+images (1):C3"
    raw_d = dense.result.raw_matrix
    assert np.abs(sym.result.raw_matrix - raw_d).max() <= 1e-8 * np.abs(raw_d).max()
    seabed = added_mass_bounded(hull, f"seabed:z={hull.vertices[:, 2].min() - 0.3}", rho=RHO, point=POINT)
    assert seabed.symmetry is None and seabed.result.method == "direct+images (1)"


def test_a_boundary_that_breaks_every_symmetry_falls_back_to_dense(ellipsoid):
    hull, _ = ellipsoid
    planes = ["wall:x=4", "seabed:z=-2", "wall:y=3"]
    result = added_mass_bounded(hull, planes, rho=RHO)
    assert result.symmetry is None and result.result.method == "direct+images (7)"
    assert "keeps none of the hull's panel symmetry D2h but the identity: dense solve" in result.result.method_reason
    with pytest.raises(BoundaryError, match=r"method 'symmetric' needs a symmetry of the hull that the boundary "
                                            r"keeps, but the boundary keeps none of the hull's panel symmetry D2h.*"
                                            r"Use method 'auto', 'direct' or 'gmres'"):
        added_mass_bounded(hull, planes, rho=RHO, method="symmetric")
    with pytest.raises(BoundaryError, match=r"Unknown method 'fmm'.*expected one of"):
        added_mass_bounded(hull, planes, rho=RHO, method="fmm")


def test_solve_symmetric_refuses_a_group_the_images_do_not_keep(ellipsoid):
    hull, group = ellipsoid
    boundary = boundary_for(["seabed:z=-1"], hull.vertices)
    problem = RadiationProblem.build(hull.vertices, hull.faces, POINT)
    with pytest.raises(BemInputError, match=r"4 of the 8 maps of D2h do not map the images"):
        solve_symmetric(problem, group=group, images=boundary.images)
    with pytest.raises(BemInputError, match=r"needs the `group`"):
        solve_symmetric(problem, images=boundary.images)


def test_cli_method_symmetric_without_a_kept_symmetry_exits_2_and_writes_nothing(tmp_path, capsys):
    from pipelines.cli import main

    out = tmp_path / "x.json"
    code = main(["added-mass", "--hull", "ellipsoid", "--axes", "3,1,0.5", "--panels", "400", "--boundary",
                 "seabed:z=-1", "--boundary", "wall:y=2", "--boundary", "wall:x=4", "--method", "symmetric",
                 "--json", str(out)])
    assert code == 2 and "keeps none of the hull's panel symmetry D2h but the identity" in capsys.readouterr().err
    assert not out.exists()


def test_the_folded_hull_takes_one_image_set_after_another(ellipsoid):
    """FoldedHull keeps the hull's folded rows: a seabed, no boundary and the seabed again, solved on it in turn,
    give the dense solves of each (a solve leaves the hull's rows as they were); a wall's images it refuses."""
    from bem.symmetric import FoldedHull, symmetry_reduction

    hull, group = ellipsoid
    problem = RadiationProblem.build(hull.vertices, hull.faces, POINT)
    seabed = boundary_for(["seabed:z=-1"], hull.vertices)
    kept = kept_symmetry(group, seabed)
    folded = FoldedHull(problem, symmetry_reduction(problem.panels, kept))
    bounded = added_mass_bounded(hull, seabed, point=POINT, method="direct").result.potentials
    free = unbounded_potentials(hull)
    for images, ref in ((seabed.images, bounded), ((), free), (seabed.images, bounded)):
        phi = folded.solve(images).potentials
        assert np.abs(phi - ref).max() <= 1e-8 * np.abs(ref).max()
    wall = boundary_for(["wall:x=3.5"], hull.vertices)   # keeps the mirrors y = 0, z = 0: not the seabed's C2v
    with pytest.raises(BemInputError, match="do not map the images"):
        folded.solve(wall.images)


def test_the_sweep_solves_each_position_folded(ellipsoid):
    hull, _ = ellipsoid
    spec = "seabed:z=-0.8..-2:3"
    auto = sweep_bounded(hull, spec, rho=RHO, point=POINT)
    dense = sweep_bounded(hull, spec, rho=RHO, point=POINT, method="direct")
    assert auto.methods == ("symmetric+images (1):C2v",) * 3 and auto.time_base_s > 0.0
    assert dense.methods == ("direct+images (1)",) * 3 and dense.time_base_s > 0.0
    np.testing.assert_allclose(auto.matrices, dense.matrices, rtol=0, atol=1e-8 * np.abs(dense.matrices).max())
    assert np.all(np.diff(auto.matrices[:, 5, 5]) < 0)   # heave added mass falls as the seabed recedes
