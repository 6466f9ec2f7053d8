"""bem.krylov.block_gmres against scipy.sparse.linalg.gmres and a direct solve."""

import numpy as np
import pytest
import scipy.sparse.linalg

from bem.krylov import block_gmres


def _system(rng, n=80, spread=0.4):
    """A well-conditioned nonsymmetric matrix (identity plus a random perturbation of norm ~ spread)."""
    return np.eye(n) + spread * rng.normal(size=(n, n)) / np.sqrt(n)


def test_each_column_equals_scipy_gmres(rng):
    a = _system(rng)
    b = rng.normal(size=(a.shape[0], 3))
    res = block_gmres(lambda v, cols: a @ v, b, rtol=1e-10, restart=20, maxiter=400)
    assert res.converged(1e-10)
    for c in range(3):
        ref, info = scipy.sparse.linalg.gmres(a, b[:, c], rtol=1e-12, restart=20, maxiter=400)
        assert info == 0
        # both solve to 1e-10 and 1e-12 relative residual; the matrix has condition number ~ 4
        np.testing.assert_allclose(res.x[:, c], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        true = np.linalg.norm(b[:, c] - a @ res.x[:, c]) / np.linalg.norm(b[:, c])
        assert true <= 1e-10 and true == pytest.approx(res.residual[c], rel=1e-3, abs=1e-16)


def test_restarts_and_iteration_count_match_scipy(rng):
    # restart 5 on a system that needs ~20 iterations: several cycles. scipy counts the
    # inner iterations; every product here is one inner step or one verification per cycle.
    a = _system(rng, n=120, spread=0.8)
    b = rng.normal(size=(120, 1))
    steps = []
    ref, info = scipy.sparse.linalg.gmres(a, b[:, 0], rtol=1e-8, restart=5, maxiter=200,
                                          callback=lambda pr: steps.append(pr), callback_type="pr_norm")
    res = block_gmres(lambda v, cols: a @ v, b, rtol=1e-8, restart=5, maxiter=2000)
    assert info == 0 and res.converged(1e-8)
    cycles = -(-len(steps) // 5)
    assert abs((res.products[0] - cycles) - len(steps)) <= 5  # the same Krylov spaces, to one cycle
    np.testing.assert_allclose(res.x[:, 0], ref, atol=1e-6 * np.abs(ref).max())


def test_columns_stop_independently_and_columns_are_passed(rng):
    # column 0 is an eigenvector (1 step), column 1 generic: the product then sees only column 1.
    a = np.diag(np.linspace(1.0, 3.0, 50)) + np.triu(0.05 * rng.normal(size=(50, 50)), 1)
    b = np.zeros((50, 2))
    b[0, 0] = 1.0
    b[:, 1] = rng.normal(size=50)
    seen = []

    def matmat(v, cols):
        seen.append(tuple(cols.tolist()))
        return a @ v

    res = block_gmres(matmat, b, rtol=1e-12, restart=60, maxiter=200)
    np.testing.assert_allclose(res.x, np.linalg.solve(a, b), rtol=0, atol=1e-10)
    assert res.products[0] < res.products[1]
    assert seen[0] == (0, 1) and (1,) in seen and all(s in ((0, 1), (0,), (1,)) for s in seen)
    assert res.calls == len(seen)


def test_zero_column_and_unverified_estimate(rng):
    a = _system(rng, n=40)
    b = np.zeros((40, 2))
    b[:, 1] = rng.normal(size=40)
    res = block_gmres(lambda v, cols: a @ v, b, rtol=1e-9, verify=False, inner_rtol=0.5e-9)
    assert np.all(res.x[:, 0] == 0.0) and res.residual[0] == 0.0
    true = np.linalg.norm(b[:, 1] - a @ res.x[:, 1]) / np.linalg.norm(b[:, 1])
    assert res.residual[1] <= 1e-9 and true < 2e-9  # the estimate, within rounding of the true residual


def test_non_convergence_is_reported_not_raised(rng):
    a = _system(rng, n=60, spread=3.0)  # far from the identity: needs many steps
    b = rng.normal(size=(60, 1))
    res = block_gmres(lambda v, cols: a @ v, b, rtol=1e-12, restart=3, maxiter=6)
    assert not res.converged(1e-12) and res.products[0] <= 8


@pytest.mark.parametrize("kwargs, message", [
    ({"rtol": 0.0}, "rtol must be a number in"),
    ({"restart": 0}, "restart must be a positive number"),
    ({"maxiter": 2.5}, "maxiter must be a positive number"),
])
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        block_gmres(lambda v, cols: v, np.ones((3, 1)), **kwargs)
