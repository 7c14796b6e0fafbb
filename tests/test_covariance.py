import numpy as np
import pytest

from rectipose import covariance


def test_helpers_build_the_expected_matrices():
    np.testing.assert_allclose(covariance.isotropic(3, 2.0), 4.0 * np.eye(3))
    np.testing.assert_allclose(covariance.diagonal([1.0, 0.0, 3.0]), np.diag([1.0, 0.0, 9.0]))
    np.testing.assert_allclose(covariance.diagonal([180.0], degrees=True), [[np.pi**2]])
    cov = covariance.grouped(
        {"s": ["a"], "e": ["b", "c"]}, {"s": 1.0, "e": 3.0}, ["a", "b", "c"], degrees=True
    )
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), np.deg2rad([1.0, 3.0, 3.0]))
    full = np.array([[2.0, 0.5], [0.5, 1.0]])
    np.testing.assert_allclose(covariance.full(full, dof=2), full)
    np.testing.assert_allclose(covariance.full(full, degrees=True), full * np.deg2rad(1) ** 2)


@pytest.mark.parametrize(
    ("matrix", "match"),
    [
        (np.ones((2, 3)), "square"),
        (np.eye(3), r"shape \(2, 2\) to match dof"),
        (np.array([[1.0, np.nan], [np.nan, 1.0]]), "finite"),
        (np.array([[1.0, 0.5], [0.1, 1.0]]), "symmetric"),
        (np.array([[1.0, 2.0], [2.0, 1.0]]), "positive semi-definite"),
        (np.zeros((2, 2)), "positive variance"),
        ("abc", "numeric"),
    ],
)
def test_check_covariance_rejects(matrix, match):
    with pytest.raises(ValueError, match=match):
        covariance.check_covariance(matrix, 2)


def test_check_covariance_names_what_is_wrong_with_a_nonzero_matrix():
    # a non-zero matrix without a positive variance is not "all zero": the message counts the negatives
    with pytest.raises(ValueError, match="got 10 negative variances") as err:
        covariance.check_covariance(-np.eye(10), 10, "time_cov")
    assert "all zero" not in str(err.value)
    with pytest.raises(ValueError, match="got 1 negative variance on") as err:
        covariance.check_covariance(np.diag([-2.0, 0.0]), 2)
    with pytest.raises(ValueError, match="all zero"):
        covariance.check_covariance(np.zeros((3, 3)), 3)
    # the eigenvalue is relative to the largest entry, and the message says so (and gives the raw one)
    m = 1e-3 * np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3e-3, -1e-3: relative -1/2
    with pytest.raises(ValueError, match=r"eigenvalue -0\.5 relative to its largest entry") as err:
        covariance.check_covariance(m, 2)
    assert "-0.001" in str(err.value)


def test_grouped_errors():
    with pytest.raises(ValueError, match="every angle in a group"):
        covariance.grouped({"g": ["a"]}, {"g": 1.0}, ["a", "b"])
    with pytest.raises(ValueError, match="Unknown angle 'z'"):
        covariance.grouped({"g": ["z"]}, {"g": 1.0}, ["a", "b"])
    with pytest.raises(ValueError, match="sd for group"):
        covariance.grouped({"g": ["a"]}, {}, ["a"])
    np.testing.assert_allclose(
        np.diag(covariance.grouped({"g": ["a"]}, {"g": 2.0}, ["a", "b"], default=0.0)), [4.0, 0.0]
    )


@pytest.mark.parametrize("kind", ["diag", "full", "singular"])
def test_factor_reproduces_covariance_on_its_range(kind):
    rng = np.random.default_rng(3)
    if kind == "diag":
        cov = np.diag([1.0, 0.0, 4.0, 2.0])
    else:
        a = rng.normal(size=(4, 4 if kind == "full" else 2))
        cov = a @ a.T
    fac = covariance.factor(cov)
    np.testing.assert_allclose(fac @ fac.T, cov, atol=1e-12 * np.abs(cov).max())
    assert fac.shape[1] == np.linalg.matrix_rank(cov)
