"""Kernels: values, hyperparameter gradients against finite differences, PSD leverage."""

from __future__ import annotations

import numpy as np
from finite_differences import assert_gradient

from lirl_ros.core.algorithms.kernels import (
    LOG_BETA_BOUNDS,
    LOG_LAMBDA_BOUNDS,
    LeveragedKernel,
    SquaredExponentialARD,
    fold_matrix,
    leverage_correlation,
)


def kernel_and_points(seed: int = 0):
    rng = np.random.default_rng(seed)
    kernel = SquaredExponentialARD(2.5, rng.uniform(0.2, 2.0, 4))
    return kernel, rng.normal(size=(7, 4)), rng.normal(size=(5, 4))


def test_value_matches_the_definition() -> None:
    kernel, x, y = kernel_and_points()
    noise = np.exp(-0.5 * 1e-2 * kernel.lambdas.sum())
    expected = kernel.beta * np.exp(-0.5 * (((x[2] - y[3]) ** 2) * kernel.lambdas).sum()) * noise
    assert np.isclose(kernel(x, y)[2, 3], expected)
    square = kernel(x)
    np.testing.assert_allclose(np.diag(square), kernel.beta)  # no position noise on the diagonal
    assert np.isclose(square[1, 2], kernel(x[1:2], x[2:3])[0, 0])


def test_dense_gradient_matches_finite_differences() -> None:
    kernel, x, y = kernel_and_points(1)
    for second in (None, y):
        _, gradient = kernel(x, second, eval_gradient=True)
        assert_gradient(lambda theta: SquaredExponentialARD.from_theta(theta)(x, second),  # noqa: B023
                        gradient, kernel.theta, rtol=1e-7, atol=1e-7)


def test_contracted_gradient_equals_dense_contraction() -> None:
    kernel, x, y = kernel_and_points(2)
    weights = np.random.default_rng(3).normal(size=(7, 5))
    k, dense = kernel(x, y, eval_gradient=True)
    np.testing.assert_allclose(
        kernel.contract_gradient(weights, k, x, y), np.einsum("ij,ijp->p", weights, dense)
    )
    square_weights = np.random.default_rng(4).normal(size=(7, 7))
    k, dense = kernel(x, eval_gradient=True)
    np.testing.assert_allclose(
        kernel.contract_gradient(square_weights, k, x),
        np.einsum("ij,ijp->p", square_weights, dense),
    )


def assert_nested_contraction_is_the_two(kernel: SquaredExponentialARD, x: np.ndarray,
                                         seed: int) -> None:
    """K(x, u) and K(u, u) with u among the rows of x (repeats included) contract via K(x, y)."""
    y_rows = np.array([4, 0, 2])  # y = the distinct inputs of u, rows of x
    columns = np.array([0, 1, 0, 2])  # u = y[columns]: a repeated input, noised off the diagonal
    y, u = x[y_rows], x[y_rows][columns]
    rng = np.random.default_rng(seed)
    cross_weights, block_weights = rng.normal(size=(7, 4)), rng.normal(size=(4, 4))
    expected = kernel.contract_gradient(cross_weights, kernel(x, u), x, u)
    expected += kernel.contract_gradient(block_weights, kernel(u), u)
    nested = kernel.contract_gradient_nested(
        cross_weights, block_weights, kernel(x, y), x, y, y_rows, fold_matrix(columns, 3)
    )
    np.testing.assert_allclose(nested, expected, rtol=1e-12, atol=1e-12)


def test_nested_contraction_equals_the_two_contractions() -> None:
    kernel, x, _ = kernel_and_points(6)
    assert_nested_contraction_is_the_two(kernel, x, 7)


def test_leveraged_kernel_gradient_matches_finite_differences() -> None:
    kernel, x, y = kernel_and_points(8)
    rng = np.random.default_rng(9)
    leverage_x, leverage_y = rng.uniform(-1, 1, len(x)), rng.uniform(-1, 1, len(y))
    value, gradient = LeveragedKernel(kernel)(x, leverage_x, y, leverage_y, eval_gradient=True)
    np.testing.assert_allclose(value, leverage_correlation(leverage_x, leverage_y) * kernel(x, y))

    def leveraged(theta: np.ndarray) -> np.ndarray:
        return LeveragedKernel(SquaredExponentialARD.from_theta(theta))(x, leverage_x, y, leverage_y)

    assert_gradient(leveraged, gradient, kernel.theta, rtol=1e-7, atol=1e-7)


def test_kernels_declare_their_hyperparameters_and_bounds() -> None:
    """theta's layout and bounds come from the kernel (scikit-learn's Hyperparameter model)."""
    kernel, _, _ = kernel_and_points()
    names = [(h.name, h.size) for h in kernel.hyperparameters]
    assert names == [("log_beta", 1), ("log_lambda", 4)]
    assert kernel.bounds() == [LOG_BETA_BOUNDS] + [LOG_LAMBDA_BOUNDS] * 4
    assert len(kernel.bounds()) == len(kernel.theta)
    assert LeveragedKernel(kernel).bounds() == kernel.bounds()
    initial = SquaredExponentialARD.initial(3)
    assert initial.beta == 5.0 and np.all(initial.lambdas == 1.0)


def test_leveraged_kernel_is_positive_semidefinite_for_random_leverages() -> None:
    rng = np.random.default_rng(5)
    base = SquaredExponentialARD(1.0, np.ones(3))
    leveraged = LeveragedKernel(base)
    for _ in range(20):
        x = rng.normal(size=(30, 3))
        leverage = rng.uniform(-1, 1, 30)
        eigenvalues = np.linalg.eigvalsh(leveraged(x, leverage))
        assert eigenvalues.min() > -1e-10
    # The correlation alone is rank two: cos(pi/2 (l - l')) = phi(l) . phi(l').
    correlation = leverage_correlation(leverage, leverage)
    assert np.linalg.matrix_rank(correlation, tol=1e-9) == 2
    # Opposite leverages are perfectly anti-correlated; l = 0 is uncorrelated with l = 1.
    np.testing.assert_allclose(
        leverage_correlation([1.0, 0.0], [-1.0, 1.0]), [[-1.0, 1.0], [0.0, 0.0]], atol=1e-12
    )


def test_a_constant_part_adds_c_everywhere_and_its_gradients_check() -> None:
    """SE-ARD + c (un-noised, the diagonal too): theta ends with log c, the dense and the
    contracted gradients against finite differences, the nested contraction unchanged."""
    plain, x, y = kernel_and_points(8)
    kernel = SquaredExponentialARD(plain.beta, plain.lambdas, bias=0.7)
    np.testing.assert_allclose(kernel(x, y), plain(x, y) + 0.7)
    np.testing.assert_allclose(np.diag(kernel(x)), plain.beta + 0.7)
    assert len(kernel.theta) == 6 and kernel.hyperparameters[-1].name == "log_bias"
    assert SquaredExponentialARD.from_theta(kernel.theta, width=4).bias == 0.7
    assert SquaredExponentialARD.from_theta(plain.theta, width=4).bias is None
    for second in (None, y):
        k, gradient = kernel(x, second, eval_gradient=True)
        assert_gradient(lambda theta, y=second: SquaredExponentialARD.from_theta(
            theta, width=4)(x, y), gradient, kernel.theta, rtol=1e-7, atol=1e-7)
        weights = np.random.default_rng(9).normal(size=k.shape)
        np.testing.assert_allclose(kernel.contract_gradient(weights, k, x, second),
                                   np.einsum("ij,ijp->p", weights, gradient))
    assert_nested_contraction_is_the_two(kernel, x, 10)
