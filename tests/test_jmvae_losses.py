"""JMVAE loss terms against hand computation in NumPy on tiny tensors (Eq. 5-7)."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from multipred.baselines import JMVAE
from multipred.baselines import _jmvae_losses as L

RNG = np.random.default_rng(7)


def t64(a):
    return torch.from_numpy(np.asarray(a, dtype=np.float64))


def np_kl_diag(mq, lq, mp, lp):
    """KL of two diagonal Gaussians, written out term by term from the densities."""
    vq, vp = np.exp(lq), np.exp(lp)
    return np.sum(0.5 * np.log(vp / vq) + (vq + (mq - mp) ** 2) / (2 * vp) - 0.5, axis=1)


def test_kl_diag_gaussians_matches_hand_computation():
    mq, lq, mp, lp = (RNG.normal(size=(4, 3)) for _ in range(4))
    got = L.kl_diag_gaussians(t64(mq), t64(lq), t64(mp), t64(lp)).numpy()
    np.testing.assert_allclose(got, np_kl_diag(mq, lq, mp, lp), rtol=1e-12)
    # a known value: N(1, 1) against N(0, e^2) in one dimension
    one = L.kl_diag_gaussians(t64([[1.0]]), t64([[0.0]]), t64([[0.0]]), t64([[2.0]])).item()
    assert one == pytest.approx(0.5 * (2.0 + (1 + 1) / np.e ** 2 - 1))
    assert np.all(got >= 0)
    assert L.kl_diag_gaussians(t64(mq), t64(lq), t64(mq), t64(lq)).abs().max().item() < 1e-14


def test_kl_diag_against_monte_carlo():
    mq, lq, mp, lp = (RNG.normal(scale=0.5, size=(1, 2)) for _ in range(4))
    s = mq + np.exp(0.5 * lq) * RNG.standard_normal((400_000, 2))

    def logpdf(x, m, lv):
        return np.sum(-0.5 * (np.log(2 * np.pi) + lv + (x - m) ** 2 / np.exp(lv)), axis=1)

    mc = np.mean(logpdf(s, mq, lq) - logpdf(s, mp, lp))
    exact = L.kl_diag_gaussians(t64(mq), t64(lq), t64(mp), t64(lp)).item()
    assert mc == pytest.approx(exact, abs=0.01)


def test_kl_standard_normal_is_the_zero_unit_case():
    m, lv = RNG.normal(size=(5, 4)), RNG.normal(size=(5, 4))
    z = np.zeros_like(m)
    np.testing.assert_allclose(L.kl_standard_normal(t64(m), t64(lv)).numpy(),
                               np_kl_diag(m, lv, z, z), rtol=1e-12)


def test_likelihood_terms():
    pre, x = RNG.normal(size=(3, 5)), RNG.uniform(size=(3, 5))
    p = 1 / (1 + np.exp(-pre))
    bern = -np.sum(x * np.log(p) + (1 - x) * np.log(1 - p), axis=1)
    np.testing.assert_allclose(L.nll(t64(pre), t64(x), "bernoulli").numpy(), bern, rtol=1e-12)
    gs = L.nll(t64(pre), t64(x), "gaussian", gaussian_var=0.5, gaussian_output="sigmoid")
    np.testing.assert_allclose(gs.numpy(), np.sum((x - p) ** 2, axis=1), rtol=1e-12)
    gl = L.nll(t64(pre), t64(x), "gaussian", gaussian_var=2.0, gaussian_output="linear")
    np.testing.assert_allclose(gl.numpy(), np.sum((x - pre) ** 2, axis=1) / 4.0, rtol=1e-12)


# --------------------------------------------------------------------- Eq. 6 and Eq. 7 end to end
def relu(a):
    return np.maximum(a, 0.0)


def np_mlp(sd, prefix, x, n_layers, act_last):
    for i in range(n_layers):
        x = x @ sd[f"{prefix}.layers.{i}.weight"].T + sd[f"{prefix}.layers.{i}.bias"]
        if i < n_layers - 1 or act_last:
            x = relu(x)
    return x


def np_encoder(sd, prefix, names, xs, latent):
    tops = [np_mlp(sd, f"{prefix}.branches.{m}", x, 2, True) for m, x in zip(names, xs)]
    out = np.concatenate(tops, axis=1) @ sd[f"{prefix}.head.weight"].T + sd[f"{prefix}.head.bias"]
    return out[:, :latent], out[:, latent:]


def np_objective(model, xs, eps, beta):
    """-Eq. 6 (and -Eq. 7 for kl) by hand from the model's weights, per-sample mean."""
    sd = {k: v.numpy() for k, v in model._net.state_dict().items()}
    names, lat = list(model.modalities), model.latent
    mu, lv = np_encoder(sd, "joint", names, xs, lat)
    z = mu + np.exp(0.5 * lv) * eps
    kl_prior = 0.5 * np.sum(np.exp(lv) + mu ** 2 - 1 - lv, axis=1)
    total = beta * kl_prior
    for m, x in zip(names, xs):
        pre = np_mlp(sd, f"decoders.{m}", z, 3, False)
        p = 1 / (1 + np.exp(-pre))
        if model.likelihoods[m] == "bernoulli":
            total = total - np.sum(x * np.log(p) + (1 - x) * np.log(1 - p), axis=1)
        else:
            total = total + np.sum((x - p) ** 2, axis=1) / (2 * model.gaussian_var)
    if model.kind == "kl":
        for m, x in zip(names, xs):
            mu_m, lv_m = np_encoder(sd, f"unimodal.{m}", [m], [x], lat)
            total = total + model.alpha * beta * np_kl_diag(mu, lv, mu_m, lv_m)
    return float(np.mean(total))


@pytest.mark.parametrize("kind", ["zero", "kl"])
@pytest.mark.parametrize("beta", [1.0, 0.3])
def test_objective_matches_hand_computation(kind, beta):
    dims = {"visual": 6, "tactile": 4}
    xs = [RNG.uniform(size=(5, d)) for d in dims.values()]
    model = JMVAE(kind=kind, modalities={"visual": [5, 3], "tactile": [4, 2]}, latent=3,
                  alpha=0.25, dtype="float64", seed=3)
    model._build(dims)
    eps = RNG.standard_normal((5, 3))
    got = model._terms(L, model._net, list(dims), [t64(x) for x in xs], beta, eps=t64(eps))
    assert got["loss"].item() == pytest.approx(np_objective(model, xs, eps, beta), rel=1e-12)
    assert ("kl_visual" in got) == (kind == "kl")


def test_direct_gradient_path_equals_autograd():
    """The in-place gradient buffers hold exactly what plain autograd computes."""
    dims = {"visual": 6, "tactile": 4}
    xs = [t64(RNG.uniform(size=(5, d))) for d in dims.values()]
    eps = t64(RNG.standard_normal((5, 3)))
    model = JMVAE(kind="kl", modalities={"visual": [5, 3], "tactile": [4, 2]}, latent=3,
                  dtype="float64", seed=1)
    model._build(dims)
    net = model._net
    model._terms(L, net, list(dims), xs, 1.0, eps=eps)["loss"].backward()
    ref = {k: p.grad.clone() for k, p in net.named_parameters()}
    net.zero_grad(set_to_none=True)
    net.set_direct(True)
    for _ in range(2):  # the second step must overwrite, not accumulate
        net.begin_step()
        model._terms(L, net, list(dims), xs, 1.0, eps=eps)["loss"].backward()
        net.check_step()
    for k, p in net.named_parameters():
        torch.testing.assert_close(p.grad, ref[k], rtol=1e-12, atol=1e-14)
