"""Samplers reproduce a known distribution with the analytic optimal velocity."""

from __future__ import annotations

import pytest
import torch

from gem4d_lite.flow.samplers import METHODS, sample

MU, SIGMA = 2.0, 0.5


def gaussian_velocity(x: torch.Tensor, t: torch.Tensor, mu: float = MU, sigma: float = SIGMA) -> torch.Tensor:
    """Optimal (marginal) velocity E[eps - x0 | x_t] for data x0 ~ N(mu, sigma^2).

    Derivation. With x_t = (1 - t) x0 + t eps, eps ~ N(0, 1) independent of x0, the pair
    (v, x_t) with v = eps - x0 is jointly Gaussian:
        E[x_t] = (1 - t) mu,         Var[x_t] = (1 - t)^2 sigma^2 + t^2 =: V(t),
        E[v]   = -mu,                Cov[v, x_t] = t Var[eps] - (1 - t) Var[x0] = t - (1 - t) sigma^2.
    For jointly Gaussian variables the conditional mean is linear:
        E[v | x_t] = E[v] + Cov[v, x_t] / Var[x_t] * (x_t - E[x_t])
                   = -mu + (t - (1 - t) sigma^2) / V(t) * (x_t - (1 - t) mu).
    Checks: t = 1 gives x - mu (noise minus data mean); t = 0 gives -x (x_0 is the data).
    The exact ODE flow of this field maps noise z at t = 1 to mu + sigma z at t = 0.
    """
    t = t.reshape((-1,) + (1,) * (x.ndim - 1)).to(x.dtype)
    var = (1 - t) ** 2 * sigma**2 + t**2
    cov = t - (1 - t) * sigma**2
    return -mu + cov / var * (x - (1 - t) * mu)


@pytest.fixture(scope="module")
def noise() -> torch.Tensor:
    return torch.randn(20000, 1, generator=torch.Generator().manual_seed(0), dtype=torch.float64)


@pytest.mark.parametrize("method", METHODS)
def test_sampler_reproduces_gaussian(method, noise):
    x = sample(gaussian_velocity, noise, steps=50, method=method)
    assert x.shape == noise.shape
    # Sampling error of the mean with 20000 samples: 0.5 / sqrt(20000) ~ 0.0035.
    assert abs(x.mean().item() - MU) < 0.02
    assert abs(x.std().item() - SIGMA) < 0.02
    # Per sample, the exact flow is the affine map z -> mu + sigma z.
    # Euler's O(dt) error is largest in the tails (about 0.06 at |z| = 4 with 50 steps).
    err = (x - (MU + SIGMA * noise)).abs()
    assert err.mean().item() < 0.02 and err.max().item() < 0.1


def test_second_order_beats_euler_at_few_steps(noise):
    exact = MU + SIGMA * noise
    err = {m: (sample(gaussian_velocity, noise, steps=4, method=m) - exact).abs().mean().item() for m in METHODS}
    assert err["heun"] < err["euler"]
    assert err["midpoint"] < err["euler"]
    # Also in the statistics the test above checks: Euler at 4 steps shrinks the std
    # by ~0.16, the second-order methods are within ~0.01.
    std_err = {m: abs(sample(gaussian_velocity, noise, steps=4, method=m).std().item() - SIGMA) for m in METHODS}
    assert std_err["heun"] < std_err["euler"] and std_err["midpoint"] < std_err["euler"]
    assert std_err["euler"] > 0.1 and max(std_err["heun"], std_err["midpoint"]) < 0.03
    # Convergence: Euler error shrinks roughly linearly, second order roughly quadratically.
    for m in METHODS:
        fine = (sample(gaussian_velocity, noise, steps=32, method=m) - exact).abs().mean().item()
        assert fine < err[m]
    assert err["heun"] < 0.5 * err["euler"] and err["midpoint"] < 0.5 * err["euler"]


def test_single_step_is_one_euler_step(noise):
    x = sample(gaussian_velocity, noise, steps=1, method="euler")
    # One step from t = 1 to 0: x = z - v(z, 1) = z - (z - mu) = mu for every sample.
    torch.testing.assert_close(x, torch.full_like(noise, MU))


def test_velocity_fn_gets_batch_times_and_no_grad():
    seen = []

    def v(x, t):
        seen.append((t.shape, t[0].item(), torch.is_grad_enabled()))
        return torch.zeros_like(x)

    z = torch.randn(3, 2, 2)
    out = sample(v, z, steps=2, method="heun")
    assert torch.equal(out, z)
    assert [s[0] for s in seen] == [(3,)] * 4
    assert [s[1] for s in seen] == [1.0, 0.5, 0.5, 0.0]
    assert not any(s[2] for s in seen)


def test_sampling_is_deterministic(noise):
    a = sample(gaussian_velocity, noise, steps=5, method="midpoint")
    b = sample(gaussian_velocity, noise, steps=5, method="midpoint")
    assert torch.equal(a, b)


def test_sampler_bad_input_raises():
    z = torch.randn(4, 2)
    with pytest.raises(ValueError, match="steps"):
        sample(gaussian_velocity, z, steps=0)
    with pytest.raises(ValueError, match="method"):
        sample(gaussian_velocity, z, steps=2, method="rk4")
    with pytest.raises(ValueError, match="t_start"):
        sample(gaussian_velocity, z, steps=2, t_start=1.5)
    with pytest.raises(ValueError, match="finite"):
        sample(gaussian_velocity, torch.full((4, 2), float("nan")), steps=2)
    with pytest.raises(ValueError, match="velocity_fn must return"):
        sample(lambda x, t: x[:, :1], z, steps=2)
