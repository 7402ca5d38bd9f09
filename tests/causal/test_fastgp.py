"""FastGPRegressor against scikit-learn's exact GaussianProcessRegressor."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from hsitool.causal.fastgp import FastGPRegressor


def _data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3))
    y = 4.0 + np.sin(1.5 * x[:, 0]) + 0.4 * x[:, 1] ** 2 + 0.2 * rng.normal(size=n)
    return x, y


def _nmae(y: np.ndarray, yhat: np.ndarray) -> float:
    return float(np.abs(y - yhat).mean() / y.mean())


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_close_to_exact_sklearn_gpr_on_small_data() -> None:
    x, y = _data(400, seed=0)
    xt, _ = _data(200, seed=1)
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.ones(3), (1e-2, 1e3)) + WhiteKernel(
        0.1, (1e-6, 1e1)
    )  # hsitool.causal.regress's exact model
    exact = GaussianProcessRegressor(kernel=kernel, normalize_y=True).fit(x, y)
    fast = FastGPRegressor().fit(x, y)
    assert fast.exact_
    k = exact.kernel_
    np.testing.assert_allclose(fast.hyper_.length_scale, k.k1.k2.length_scale, rtol=0.02)
    assert fast.hyper_.noise == pytest.approx(k.k2.noise_level, rel=0.02)
    np.testing.assert_allclose(fast.predict(xt), exact.predict(xt), atol=0.01)


def test_nystrom_path_keeps_nmae() -> None:
    x, y = _data(1500, seed=2)
    xt, yt = _data(300, seed=3)
    exact = FastGPRegressor(n_hyper=400, exact_max=5000).fit(x, y)
    fast = FastGPRegressor(n_hyper=400, exact_max=500, n_inducing=300).fit(x, y)
    assert not fast.exact_ and fast.basis_.shape == (300, 3)
    n_exact, n_fast = _nmae(yt, exact.predict(xt)), _nmae(yt, fast.predict(xt))
    assert abs(n_fast - n_exact) <= 0.05 * n_exact


def test_deterministic_and_sklearn_compatible() -> None:
    x, y = _data(300, seed=4)
    a = FastGPRegressor(n_hyper=100, exact_max=100, n_inducing=80, seed=3).fit(x, y)
    b = clone(a).fit(x, y)
    np.testing.assert_array_equal(a.predict(x[:20]), b.predict(x[:20]))
    assert a.get_params()["n_inducing"] == 80
    assert a.score(x, y) > 0.8


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="not fitted"):
        FastGPRegressor().predict(np.zeros((2, 1)))
    with pytest.raises(ValueError, match="rows"):
        FastGPRegressor().fit(np.zeros((3, 1)), np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        FastGPRegressor().fit(np.array([[0.0], [np.nan]]), np.zeros(2))
    model = FastGPRegressor().fit(np.arange(10.0)[:, None], np.arange(10.0))
    with pytest.raises(ValueError, match="features"):
        model.predict(np.zeros((2, 2)))
