"""Loss terms of the JMVAE objectives (paper Eq. 6 and Eq. 7), on torch tensors.

Every function returns one value per sample (summed over features or latent dimensions); the
training loop averages over the minibatch. Requires torch (imported by ``jmvae.py`` lazily).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

LIKELIHOODS = ("bernoulli", "gaussian")
GAUSSIAN_OUTPUTS = ("sigmoid", "linear")


def kl_diag_gaussians(mu_q, logvar_q, mu_p, logvar_p):
    """``KL(N(mu_q, diag e^logvar_q) || N(mu_p, diag e^logvar_p))`` per sample (row)."""
    return 0.5 * torch.sum(logvar_p - logvar_q
                           + (torch.exp(logvar_q) + (mu_q - mu_p) ** 2) * torch.exp(-logvar_p)
                           - 1.0, dim=1)


def kl_standard_normal(mu, logvar):
    """``KL(N(mu, diag e^logvar) || N(0, I))`` per sample: the prior term of Eq. 5 and 6."""
    return 0.5 * torch.sum(torch.exp(logvar) + mu ** 2 - 1.0 - logvar, dim=1)


def output_mean(pre, likelihood: str, gaussian_output: str = "sigmoid"):
    """Mean of ``p(x | z)`` from the decoder's last linear layer ``pre``."""
    if likelihood == "bernoulli" or gaussian_output == "sigmoid":
        return torch.sigmoid(pre)
    return pre


def nll(pre, x, likelihood: str, *, gaussian_var: float = 0.5, gaussian_output: str = "sigmoid"):
    """``-log p(x | z)`` per sample, up to an additive constant that does not depend on z.

    ``bernoulli``: ``pre`` are logits; the exact Bernoulli cross-entropy summed over features.
    ``gaussian``: mean ``output_mean(pre)``, fixed variance ``gaussian_var``; returns
    ``sum (x - mean)^2 / (2 gaussian_var)`` (the ``0.5 d log(2 pi var)`` constant is left out).
    With the default variance 0.5 this is the summed squared error.
    """
    if likelihood == "bernoulli":
        return F.binary_cross_entropy_with_logits(pre, x, reduction="none").sum(dim=1)
    mean = output_mean(pre, likelihood, gaussian_output)
    return torch.sum((x - mean) ** 2, dim=1) / (2.0 * gaussian_var)


def negative_objective(kl_prior, nlls: dict, kl_unimodal: dict | None = None, *,
                       alpha: float = 0.0, beta: float = 1.0) -> dict:
    """Minibatch mean of the negated JMVAE objective, with its terms.

    ``-L_JM = beta KL(q(z|x) || p(z)) + sum_m E_q[-log p(x_m|z)]`` (Eq. 6, JMVAE-zero) and
    ``-L_JM(KL) = -L_JM + alpha beta sum_m KL(q(z|x) || q(z|x_m))`` (Eq. 7, JMVAE-kl); with
    encoders for larger subsets ``S`` their terms ``KL(q(z|x) || q(z|x_S))`` join the sum.
    ``beta`` is the KL warm-up weight (1 outside the warm-up); it scales every KL term.

    Parameters
    ----------
    kl_prior : tensor (batch,)
    nlls : dict of tensors (batch,)
        One reconstruction term per modality (single-sample estimates of the expectation).
    kl_unimodal : dict of tensors (batch,), optional
        ``KL(q(z|all) || q(z|x_S))`` per subset encoder, keyed by the subset's name (a
        modality's name, or the members joined by ``+``); None for JMVAE-zero.

    Returns
    -------
    dict
        ``"loss"`` (the scalar to minimise), ``"kl_prior"``, ``"nll_<m>"`` and, for JMVAE-kl,
        ``"kl_<subset>"``: all minibatch means (tensors).
    """
    terms = {"kl_prior": kl_prior.mean()}
    per_sample = beta * kl_prior
    for m, v in nlls.items():
        terms[f"nll_{m}"] = v.mean()
        per_sample = per_sample + v
    if kl_unimodal:
        for m, v in kl_unimodal.items():
            terms[f"kl_{m}"] = v.mean()
            per_sample = per_sample + (alpha * beta) * v
    terms["loss"] = per_sample.mean()
    return terms
