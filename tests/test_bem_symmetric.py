"""Symmetry-reduced solves against the full dense solve: mirrors, k-fold rotations, errors."""

import numpy as np
import pytest

import bem
import hulls.generators as gen
from bem.operators import PanelGeometry
from bem.solver import solve_potentials, tensor_from_potentials
from bem.symmetric import (
    MeshNotInvariantError,
    panel_permutations,
    solve_potentials_symmetric,
    symmetry_reduction,
)
from hulls.symmetry import declared_symmetry
from kirchhoff.symmetry import SymmetryGroup
from kirchhoff.symmetry import abelian_subgroup as _abelian_subgroup
from kirchhoff.symmetry import characters as _characters
from kirchhoff.symmetry import multiplication_table as _multiplication_table

POINT = np.array([0.3, -0.2, 0.1])  # off every symmetry element: exercises the move of the rotation columns


@pytest.fixture(scope="module")
def ellipsoid_case():
    h = gen.ellipsoid(axes=(3.0, 1.0, 0.5), panels=1000)
    return h, solve_potentials(h.vertices, h.faces, POINT, method="direct")


@pytest.fixture(scope="module", params=[3, 4])
def screw_case(request):
    h = gen.screw_shell(k=request.param, panels=1000)
    return request.param, h, solve_potentials(h.vertices, h.faces, POINT, method="direct")


def relative(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("spec, order, n_problems", [("xz", 2, 2), ("xz,xy", 4, 4), ("xy,xz,yz", 8, 6)])
def test_mirror_groups_equal_full_solve(ellipsoid_case, spec, order, n_problems):
    h, full = ellipsoid_case
    group = declared_symmetry(spec)
    red = symmetry_reduction(PanelGeometry.from_mesh(h.vertices, h.faces), group)
    assert red.group.order == order
    assert len(red.problem_sizes) == n_problems
    assert sum(red.problem_sizes) <= h.n_panels
    assert max(red.problem_sizes) <= 1.25 * h.n_panels / order
    sym = solve_potentials_symmetric(h.vertices, h.faces, POINT, group=group, reduction=red)
    assert sym.method == f"symmetric:{red.group.name}"
    assert relative(sym.potentials, full.potentials) < 1e-10
    np.testing.assert_array_equal(sym.neumann, full.neumann)
    jj_sym = tensor_from_potentials(sym.potentials, sym.neumann, sym.areas, 1025.0)
    jj_full = tensor_from_potentials(full.potentials, full.neumann, full.areas, 1025.0)
    assert relative(jj_sym, jj_full) < 1e-10


def test_kfold_rotation_equals_full_solve(screw_case):
    k, h, full = screw_case
    group = SymmetryGroup.rotation([1.0, 0.0, 0.0], k)
    red = symmetry_reduction(PanelGeometry.from_mesh(h.vertices, h.faces), group)
    # only the characters m = 0 and m = +-1 carry modes; m = -1 is the conjugate of m = +1
    assert len(red.problem_sizes) == 2
    assert red.is_complex.tolist().count(True) == 1
    assert all(s == h.n_panels // k for s in red.problem_sizes)
    sym = solve_potentials_symmetric(h.vertices, h.faces, POINT, group=group, reduction=red)
    assert relative(sym.potentials, full.potentials) < 1e-10


def test_detected_group_keeps_only_panel_maps(screw_case):
    """detect_symmetry finds D_k on the vertex set of the screw; its faces only have C_k."""
    k, h, full = screw_case
    sym = solve_potentials_symmetric(h.vertices, h.faces, POINT)
    assert sym.method == f"symmetric:C{k}"
    assert relative(sym.potentials, full.potentials) < 1e-10


def test_non_invariant_mesh_is_rejected(ellipsoid_case):
    h, _ = ellipsoid_case
    v = np.array(h.vertices)
    v[5] *= 1.0 + 1e-4  # one vertex moved off its mirror image
    with pytest.raises(MeshNotInvariantError, match=r"not invariant under the reflection .*method='direct'"):
        solve_potentials_symmetric(v, h.faces, group=declared_symmetry("xz"))
    with pytest.raises(MeshNotInvariantError, match=r"rotation by 90 deg about \(1, 0, 0\)"):
        panel_permutations(PanelGeometry.from_mesh(h.vertices, h.faces), declared_symmetry("c4:x"))


def test_differently_split_faces_are_rejected():
    """Same vertex set, one quad split along its other diagonal: the panels no longer map onto each other."""
    h = gen.ellipsoid(axes=(3.0, 1.0, 0.5), panels=400)
    f = np.array(h.faces)
    edges = {}
    pair = None
    for i, tri in enumerate(f):  # find two faces sharing an edge and flip it
        for a in range(3):
            e = tuple(sorted((tri[a], tri[(a + 1) % 3])))
            if e in edges and i > 50:
                pair = (edges[e], i, e)
                break
            edges[e] = i
        if pair:
            break
    i, j, (a, b) = pair
    c = [x for x in f[i] if x not in (a, b)][0]
    d = [x for x in f[j] if x not in (a, b)][0]
    # keep the orientation of face i: rotate it so that (a, b) is in order (x, a, b) or (x, b, a)
    ti = list(f[i])
    k = ti.index(c)
    p, q = ti[(k + 1) % 3], ti[(k + 2) % 3]
    f[i] = [c, p, d]
    f[j] = [c, d, q]
    with pytest.raises(MeshNotInvariantError, match=r"panel \d+ .* maps to a point"):
        solve_potentials_symmetric(h.vertices, f, group=declared_symmetry("xz,xy,yz"))


def test_characters_and_abelian_subgroup():
    d4h = SymmetryGroup.combine(SymmetryGroup.rotation([0, 0, 1], 4), SymmetryGroup.mirror([0, 0, 1]),
                                SymmetryGroup.mirror([1, 0, 0]))
    assert d4h.order == 16
    table = _multiplication_table(d4h.elements)
    sub = _abelian_subgroup(table)
    assert len(sub) == 8  # C4h: the 4-fold rotations times the horizontal mirror
    E = d4h.elements[sub]
    assert np.abs(np.einsum("aij,bjk->abik", E, E) - np.einsum("bij,ajk->abik", E, E)).max() < 1e-12
    c6 = SymmetryGroup.rotation([1, 0, 0], 6)
    t6 = _multiplication_table(c6.elements)
    chi = _characters(t6)
    assert chi.shape == (6, 6)
    np.testing.assert_allclose(np.abs(chi), 1.0, atol=1e-14)
    np.testing.assert_allclose(chi[:, t6], chi[:, :, None] * chi[:, None, :], atol=1e-12)
    # orthogonality of distinct characters
    np.testing.assert_allclose(chi @ chi.conj().T / 6, np.eye(6), atol=1e-12)


def test_folded_products_and_range_basis(rng):
    """The one-pass product of all folded problems equals numpy's; P.T = U V with rank(P) columns."""
    from bem.symmetric import _folded_products, _range_basis

    sizes = np.array([37, 23, 30], dtype=np.int64)
    is_cplx = np.array([False, True, False])
    offset = np.array([0, 37 * 37, 37 * 37 + 23 * 23], dtype=np.int64)
    mats = [rng.normal(size=(n, n)) + (1j * rng.normal(size=(n, n)) if c else 0.0) for n, c in zip(sizes, is_cplx)]
    folded_r = np.concatenate([a.real.ravel() for a in mats])
    folded_i = np.concatenate([np.imag(a).ravel() for a in mats])
    owner = [0, 0, 0, 1, 1, 2]  # three columns of problem 0 (a pair and a single), two of 1, one of 2
    pair_char = np.array([0, 0, 1, 2], dtype=np.int64)
    pair_cols = np.array([[0, 1], [2, -1], [3, 4], [5, -1]], dtype=np.int64)
    length = 2 * 23
    xs = [rng.normal(size=sizes[c]) + (1j * rng.normal(size=sizes[c]) if is_cplx[c] else 0.0) for c in owner]
    xt = np.zeros((len(owner), length))
    for j, (c, x) in enumerate(zip(owner, xs)):
        n = sizes[c]
        xt[j, :n] = x.real
        if is_cplx[c]:
            xt[j, n:2 * n] = x.imag
    for live in (np.ones(6, dtype=bool), np.array([False, True, True, True, False, False])):
        out = np.full_like(xt, np.nan)
        _folded_products(folded_r, folded_i, offset, sizes, is_cplx, pair_char, pair_cols, live, xt, out)
        for j, (c, x) in enumerate(zip(owner, xs)):
            n = sizes[c]
            if not live[j]:
                assert np.isnan(out[j]).all()  # not written
                continue
            got = out[j, :n] + (1j * out[j, n:2 * n] if is_cplx[c] else 0.0)
            np.testing.assert_allclose(got, mats[c] @ x, rtol=1e-12, atol=1e-12)
    h = gen.screw_shell(k=3, panels=300)
    red = symmetry_reduction(PanelGeometry.from_mesh(h.vertices, h.faces), SymmetryGroup.rotation([1.0, 0, 0], 3))
    for c, proj in enumerate(red.projectors):
        u, v = _range_basis(proj)
        assert u.shape[1] == 2  # m = 0: (p, u); m = 1: one transverse rotation and one translation
        np.testing.assert_allclose(u @ v, proj.T, atol=1e-12)


@pytest.mark.parametrize("kind, spec", [("ellipsoid", "xy,xz,yz"), ("screw4", "c4:x"), ("screw3", "c3:x")])
def test_panel_permutations_match_nearest_centroids(kind, spec):
    """Maps composed from earlier elements (perm_a o perm_b) equal the nearest-centroid maps of every element."""
    h = gen.ellipsoid(axes=(3.0, 1.0, 0.5), panels=600) if kind == "ellipsoid" else gen.screw_shell(k=int(kind[5:]),
                                                                                                      panels=600)
    geometry = PanelGeometry.from_mesh(h.vertices, h.faces)
    group = declared_symmetry(spec)
    perms = panel_permutations(geometry, group)
    c, c0 = geometry.centroids, group.center
    for e, Q in enumerate(group.elements):
        mapped = c0 + (c - c0) @ Q.T
        nearest = np.argmin(((mapped[:, None, :] - c[None, :, :]) ** 2).sum(axis=2), axis=1)
        np.testing.assert_array_equal(perms[e], nearest)


def test_lockstep_gmres_matches_separate_solves(rng):
    """GMRES in lockstep over problems of different sizes: the solutions, and as many products per column
    as GMRES on each problem alone (the zero padding of the shorter problem changes nothing)."""
    from bem.krylov import block_gmres

    sizes = [40, 25]
    mats = [np.eye(n) + 0.3 * rng.normal(size=(n, n)) / np.sqrt(n) for n in sizes]
    rhs = [rng.normal(size=(n, 2)) for n in sizes]
    owner = [(0, 0), (0, 1), (1, 0), (1, 1)]
    stacked = np.zeros((max(sizes), 4))
    for j, (c, q) in enumerate(owner):
        stacked[: sizes[c], j] = rhs[c][:, q]

    def product(v, columns):
        out = np.zeros_like(v)
        for a, j in enumerate(columns):
            c = owner[j][0]
            out[: sizes[c], a:a + 1] = mats[c] @ v[: sizes[c], a:a + 1]
        return out

    res = block_gmres(product, stacked, rtol=1e-11, restart=60, maxiter=300, inner_rtol=0.5e-11, verify=False)
    x, products, residual = res.x.T, res.products, res.residual
    assert residual.max() <= 1e-11
    for j, (c, q) in enumerate(owner):
        np.testing.assert_allclose(x[j, : sizes[c]], np.linalg.solve(mats[c], rhs[c][:, q]), rtol=1e-9, atol=1e-10)
        assert np.all(x[j, sizes[c]:] == 0.0)
        alone = block_gmres(lambda v, cols, a=mats[c]: a @ v, rhs[c][:, q:q + 1], rtol=1e-11, restart=60,
                            maxiter=300, inner_rtol=0.5e-11, verify=False).calls
        assert products[j] == alone


def test_stalled_folded_gmres_falls_back_to_lu(monkeypatch, caplog):
    """A folded problem whose GMRES cannot reach SUB_RTOL is solved by LU: the same potentials."""
    import logging

    import bem.symmetric as sym

    h = gen.screw_shell(k=3, panels=300)
    ref = solve_potentials_symmetric(h.vertices, h.faces, group=declared_symmetry("c3:x"), sub_solver="lu")
    monkeypatch.setattr(sym, "SUB_RTOL", 1e-300)  # unreachable: every problem stalls at max_products
    with caplog.at_level(logging.INFO, logger="bem.symmetric"):
        got = solve_potentials_symmetric(h.vertices, h.faces, group=declared_symmetry("c3:x"))
    assert "solving by LU" in caplog.text
    assert relative(got.potentials, ref.potentials) < 1e-12


def test_folded_operator_is_a_block_diagonal_matrix(rng):
    """FoldedOperator against the dense block-diagonal matrix it stands for (complex blocks as [[Ar, -Ai], [Ai, Ar]]):
    matmat, the lockstep-GMRES solve and the LU solve."""
    from bem.symmetric import FoldedOperator

    sizes, cplx = [7, 5, 4], [False, True, False]
    op = FoldedOperator.allocate(sizes, cplx)
    dense = np.zeros(op.shape)
    for c, (n, is_c) in enumerate(zip(sizes, cplx)):
        a = 2.0 * np.eye(n) + 0.2 * rng.normal(size=(n, n)) + (0.2j * rng.normal(size=(n, n)) if is_c else 0.0)
        span = slice(int(op.offset[c]), int(op.offset[c]) + n * n)
        op.folded_r[span] = a.real.ravel()
        if is_c:
            op.folded_i[span] = a.imag.ravel()
        seg = op.segments[c]
        block = np.block([[a.real, -a.imag], [a.imag, a.real]]) if is_c else a
        dense[seg, seg] = block
    assert op.shape == (7 + 2 * 5 + 4,) * 2
    X = rng.normal(size=(op.shape[0], 3))
    np.testing.assert_allclose(op.matmat(X), dense @ X, rtol=1e-13, atol=1e-13)
    B = dense @ X
    B[op.segments[2], 1] = 0.0  # a column without block 2: that block is not solved for it
    want = np.linalg.solve(dense, B)
    np.testing.assert_allclose(op.solve(B), want, rtol=0, atol=1e-9)  # GMRES to SUB_RTOL = 1e-11
    assert op.iterations > 0
    op.factor()
    np.testing.assert_allclose(op.solve(B), want, rtol=0, atol=1e-12)


def test_a_symmetric_hull_stored_in_float32_and_rotated_keeps_its_reduction(ellipsoid_case):
    """An STL stores float32 coordinates: a D2h hull written in rotated axes has mirror vertices that
    differ by ~1e-7 of its size. Detection (rtol 1e-6) finds D2h; the panel check must accept it
    too, and the folded solve must equal the dense one to the float32 rounding (~1e-6)."""
    from scipy.spatial.transform import Rotation

    h, _ = ellipsoid_case
    R = Rotation.from_euler("xyz", [0.3, 0.5, 0.7]).as_matrix()
    v = (h.vertices @ R.T).astype(np.float32).astype(np.float64)
    geom = PanelGeometry.from_mesh(v, h.faces)
    reduction = symmetry_reduction(geom, None, v, h.faces)
    assert reduction.group.order == 8
    dense = solve_potentials(v, h.faces, (0.0, 0.0, 0.0), method="direct")
    folded = solve_potentials_symmetric(v, h.faces, (0.0, 0.0, 0.0), reduction=reduction)
    def tensor(sol):
        return tensor_from_potentials(sol.potentials, sol.neumann, sol.geometry.areas, 1025.0)

    assert relative(tensor(folded), tensor(dense)) < 1e-5


def test_auto_folds_on_the_part_of_the_vertex_symmetry_the_panels_keep():
    """A box exported with one diagonal per face: its vertices have D2h, its triangles only D2; the
    solve folds on D2 (it used to be solved whole) and equals the dense solve."""
    import trimesh

    from hulls import validate_hull
    from hulls.refine import refine_flat

    m = trimesh.creation.box((1.2, 0.8, 0.6))
    box = refine_flat(validate_hull(m.vertices, m.faces, name="box"), 3)
    folded = bem.added_mass(box, symmetry="auto")
    dense = bem.added_mass(box, symmetry=None, method="direct")
    assert folded.diagnostics.method == "symmetric:D2"
    # the folded blocks are solved by GMRES, the dense matrix by LU: measured 3e-8 of the largest term
    assert np.abs(folded.raw_matrix - dense.raw_matrix).max() <= 1e-7 * np.abs(dense.matrix).max()


@pytest.mark.parametrize("segments", [18, 20])
def test_a_hull_of_revolution_folds_on_all_its_segments(segments):
    """The vertices of a lathed spheroid are axial (above 12 segments detection reports a body of
    revolution, represented by quarter turns in the 6x6 tensor), its panels keep the turns of its k
    segments: the solve folds on C_k (two problems of N/k) and equals the dense solve. 18 segments have
    no quarter turn at all."""
    import trimesh

    from bem.symmetric import panel_turn_order
    from hulls import validate_hull

    t = np.linspace(0.0, np.pi, 13)
    lathe = trimesh.creation.revolve(np.c_[0.5 * np.sin(t), -1.5 * np.cos(t)], sections=segments)
    h = validate_hull(lathe.vertices, lathe.faces, name="lathe")
    geometry = PanelGeometry.from_mesh(h.vertices, h.faces)
    assert panel_turn_order(geometry, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)) == segments
    assert panel_turn_order(geometry, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == 1  # not about a transverse axis
    folded = bem.added_mass(h, symmetry="auto")
    assert folded.diagnostics.method == f"symmetric:C{segments}"
    assert bem.solver.solve_plan(h).group_order == segments
    dense = bem.added_mass(h, symmetry=None, method="direct")
    # folded blocks by GMRES against dense LU: measured 4e-13 of the largest term (20 segments)
    assert np.abs(folded.raw_matrix - dense.raw_matrix).max() <= 1e-9 * np.abs(dense.matrix).max()
