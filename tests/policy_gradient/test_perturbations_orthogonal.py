"""fdm.perturbations(kind="orthogonal"): blocks of random orthonormal directions with the Gaussian
kind's second moment, and the regression noise they save at a fixed budget (lecture §3.2, I ≈ 2K)."""

import numpy as np
import pytest

from course.policy_gradient import finite_differences as fdm


@pytest.mark.parametrize("k, i", [(1, 3), (2, 2), (2, 6), (5, 10)])
def test_blocks_of_orthonormal_directions(k, i):
    d = fdm.perturbations(k, np.random.default_rng(0), scale=0.3, n_perturbations=i, kind="orthogonal")
    assert d.shape == (i, k)
    np.testing.assert_allclose(d.T @ d, i * 0.3**2 * np.eye(k), atol=1e-12)
    for block in d.reshape(i // k, k, k):
        np.testing.assert_allclose(block @ block.T, k * 0.3**2 * np.eye(k), atol=1e-12)


def test_directions_are_random_and_uniform():
    """Haar directions: the first direction's angle is uniform on the circle (Kolmogorov–Smirnov)."""
    from scipy.stats import kstest

    rng = np.random.default_rng(1)
    angles = [np.arctan2(*fdm.perturbations(2, rng, 1.0, 2, "orthogonal")[0][::-1]) for _ in range(2000)]
    assert kstest(angles, "uniform", args=(-np.pi, 2 * np.pi)).pvalue > 1e-3


def test_noise_of_the_regression_gaussian_versus_orthogonal():
    """tr (ΔΘᵀΔΘ)⁻¹ (the regression's noise at a fixed budget): orthogonal K/(I·scale²) exactly,
    Gaussian K/((I-K-1)·scale²) on average (inverse Wishart)."""
    rng = np.random.default_rng(2)
    k, i = 3, 12
    orth = [np.trace(np.linalg.inv(d.T @ d)) for d in (fdm.perturbations(k, rng, 1.0, i, "orthogonal") for _ in range(200))]
    gauss = [np.trace(np.linalg.inv(d.T @ d)) for d in (fdm.perturbations(k, rng, 1.0, i, "gaussian") for _ in range(4000))]
    np.testing.assert_allclose(orth, k / i, rtol=1e-10)
    assert np.mean(gauss) == pytest.approx(k / (i - k - 1), rel=0.05)


def test_orthogonal_needs_whole_blocks():
    with pytest.raises(ValueError, match="multiple of 2"):
        fdm.perturbations(2, np.random.default_rng(0), 0.1, 3, "orthogonal")
