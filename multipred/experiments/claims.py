"""Checks of the paper's claims against a run's metrics: each gives True, False or None (not
testable with this run, e.g. a model left out, or a simulated-suite analysis on physical data)."""

from __future__ import annotations

import numpy as np
from scipy import stats

from multipred.experiments.paper import CLAIMS, PHYSICAL_RSA, SIM_ROC
from multipred.experiments.profiles import CONDITIONS

PCN, JZ, JK = "multipred", "jmvae-zero", "jmvae-kl"


def mean_rho_p(rho: float, n: int) -> float:
    """Two-sided p of a Spearman rho of ``n`` pairs (t with n - 2 degrees of freedom)."""
    if n < 3:
        return float("nan")
    rho = min(max(rho, -0.999999), 0.999999)
    t = rho * ((n - 2) / (1 - rho * rho)) ** 0.5
    return float(2 * stats.t.sf(abs(t), n - 2))


def _missing_conditions(models: dict) -> list:
    """The paper's conditions (``both``, ``visual``, ``tactile``) absent from some model's RSA."""
    return [c for c in CONDITIONS if any(c not in ((mm or {}).get("rsa") or {})
                                         for mm in models.values())]


def _pooled(models, name, cond):
    return models[name]["rsa"][cond]["pooled"]


def check_claims(models: dict, suite: str, alpha: float) -> dict:
    """Evaluate every claim of :data:`multipred.experiments.paper.CLAIMS`.

    Returns ``{claim: {"text", "reproduced", "evidence"}}``.
    """
    out = {}

    def put(key, ok, evidence):
        out[key] = {"text": CLAIMS[key], "reproduced": ok, "evidence": evidence}

    missing = _missing_conditions(models)
    if missing:
        for key in CLAIMS:
            put(key, None, "the paper's claims are about its two senses; this run has no "
                f"condition {', '.join(missing)}")
        return out
    have = set(models)
    if {PCN, JZ, JK} <= have:
        rows, ok = [], True
        for c in CONDITIONS:
            r = {m: _pooled(models, m, c)["mean_rho"] for m in (PCN, JZ, JK)}
            ok &= r[PCN] > max(r[JZ], r[JK])
            rows.append(f"{c}: {r[PCN]:.3f} vs {r[JZ]:.3f} / {r[JK]:.3f}")
        put("mpn_beats_jmvae_rsa", bool(ok), "; ".join(rows))
        ps = {m: _pooled(models, m, "visual")["p_mean_rho"] for m in (PCN, JZ, JK)}
        put("all_models_significant_visual", all(p < alpha for p in ps.values()),
            ", ".join(f"{m} p={p:.2g}" for m, p in ps.items()))
    else:
        for k in ("mpn_beats_jmvae_rsa", "all_models_significant_visual"):
            put(k, None, "needs multipred, jmvae-zero and jmvae-kl")
    if JZ in have:
        f = _pooled(models, JZ, "tactile")["fraction_significant"]
        put("jmvae_zero_fails_tactile", f < 0.5, f"{100 * f:.1f} % of samples significant "
            f"(paper {100 * PHYSICAL_RSA['tactile'][JZ][1]:.2f} %)")
    else:
        put("jmvae_zero_fails_tactile", None, "needs jmvae-zero")
    if PCN in have:
        f = _pooled(models, PCN, "tactile")["fraction_significant"]
        put("mpn_significant_tactile", f > 0.5, f"{100 * f:.1f} % of samples significant "
            f"(paper {100 * PHYSICAL_RSA['tactile'][PCN][1]:.2f} %)")
    else:
        put("mpn_significant_tactile", None, "needs multipred")
    gen = [m for m in (PCN, JZ, JK) if m in have]
    for key, mod, best in (("mpn_best_visual_reconstruction", "visual", PCN),
                           ("jmvae_kl_best_tactile_reconstruction", "tactile", JK)):
        if len(gen) == 3:
            rows, ok = [], True
            for c in CONDITIONS:
                e = {m: models[m]["reconstruction"][c][mod]["mean_mse"] for m in gen}
                ok &= min(e, key=e.get) == best
                rows.append(f"{c}: " + ", ".join(f"{m} {v:.4g}" for m, v in e.items()))
            put(key, bool(ok), "; ".join(rows))
        else:
            put(key, None, "needs multipred, jmvae-zero and jmvae-kl")
    if "random" in have:
        r = _pooled(models, "random", "both")
        put("random_control_null", r["fraction_significant"] < 0.05,
            f"{100 * r['fraction_significant']:.1f} % of samples significant; mean rho "
            f"{r['mean_rho']:.3f} (the shared zero diagonal biases rowwise rho upwards at small n)")
    else:
        put("random_control_null", None, "needs the random control")
    if suite != "sim":
        for k in ("sim_all_sets_significant", "sim_loop_closures", "sim_roc"):
            put(k, None, "a claim about the simulated suite")
        return out
    if PCN not in have:
        for k in ("sim_all_sets_significant", "sim_loop_closures", "sim_roc"):
            put(k, None, "needs multipred")
        return out
    sets = models[PCN]["rsa"]["both"]["sets"]
    ps = {s: mean_rho_p(v["mean_rho"], v["n"]) for s, v in sets.items()}
    put("sim_all_sets_significant", all(p < alpha and sets[s]["mean_rho"] > 0
                                        for s, p in ps.items()),
        ", ".join(f"{s} {sets[s]['mean_rho']:.3f} (p={p:.2g})" for s, p in ps.items()))
    vc = models[PCN].get("viewcells")
    if vc is None:
        put("sim_loop_closures", None, "no view-cell result")
    else:
        cl = vc["closures"]

        def between(a, b):
            return cl.get(f"{a}->{b}", 0) + cl.get(f"{b}->{a}", 0)

        pairs = {f"{a}-{b}": between(a, b) for a, b in (("test2", "test3"), ("test5", "test6"),
                                                         ("test1", "test5"))}
        put("sim_loop_closures", all(v > 0 for v in pairs.values()),
            ", ".join(f"{k}: {v} events" for k, v in pairs.items())
            + "; loop-closure quality " + ("n/a" if vc.get("loop_closure_quality") is None
                                           else f"{100 * vc['loop_closure_quality']:.1f} %"))
    roc = models[PCN].get("roc_2_3")
    if roc is None:
        put("sim_roc", None, "no ROC result")
    else:
        put("sim_roc", roc["auc"] >= SIM_ROC["auc"] - 0.1,
            f"AUC {roc['auc']:.3f} (paper {SIM_ROC['auc']}), best threshold "
            f"{roc['best_threshold']:.3f} (paper {SIM_ROC['best_threshold']})")
    return out


def claim_margins(models: dict, suite: str, alpha: float) -> dict:
    """Per claim, the numbers its rule compares, as margins that are positive where it holds.

    ``{claim: {part: margin}}``; a claim the run cannot test is left out. Comparisons between
    models are differences within the run (over seeds: paired per-seed differences):
    ``mpn_beats_jmvae_rsa`` gives, per condition, MultiPredNet's mean rho minus the better
    JMVAE's; the reconstruction claims the runner-up's MSE minus the named model's;
    ``all_models_significant_visual`` ``log10(alpha / p)`` of the least significant model; the
    fraction claims the distance of the fraction from its bound; ``sim_all_sets_significant``
    the smallest ``mean rho - rho_critical(n)`` over the sets; ``sim_loop_closures`` the fewest
    events of a pair of sets; ``sim_roc`` the AUC minus its bound.
    """
    from multipred.analysis import rho_critical

    out: dict = {}
    if _missing_conditions(models):
        return out
    have = set(models)
    if {PCN, JZ, JK} <= have:
        out["mpn_beats_jmvae_rsa"] = {
            c: _pooled(models, PCN, c)["mean_rho"]
            - max(_pooled(models, m, c)["mean_rho"] for m in (JZ, JK)) for c in CONDITIONS}
        p = max(_pooled(models, m, "visual")["p_mean_rho"] for m in (PCN, JZ, JK))
        out["all_models_significant_visual"] = {
            "log10(alpha/p)": float(np.log10(alpha / max(p, 1e-300)))}
    if JZ in have:
        out["jmvae_zero_fails_tactile"] = {
            "0.5 - fraction": 0.5 - _pooled(models, JZ, "tactile")["fraction_significant"]}
    if PCN in have:
        out["mpn_significant_tactile"] = {
            "fraction - 0.5": _pooled(models, PCN, "tactile")["fraction_significant"] - 0.5}
    gen = [m for m in (PCN, JZ, JK) if m in have]
    if len(gen) == 3:
        for key, mod, best in (("mpn_best_visual_reconstruction", "visual", PCN),
                               ("jmvae_kl_best_tactile_reconstruction", "tactile", JK)):
            out[key] = {}
            for c in CONDITIONS:
                e = {m: models[m]["reconstruction"][c][mod]["mean_mse"] for m in gen}
                out[key][c] = min(v for m, v in e.items() if m != best) - e[best]
    if "random" in have:
        out["random_control_null"] = {
            "0.05 - fraction": 0.05 - _pooled(models, "random", "both")["fraction_significant"]}
    if suite != "sim" or PCN not in have:
        return out
    sets = models[PCN]["rsa"]["both"]["sets"]
    out["sim_all_sets_significant"] = {"min(mean rho - rho_critical)": min(
        v["mean_rho"] - rho_critical(v["n"], alpha) for v in sets.values())}
    vc = models[PCN].get("viewcells")
    if vc is not None:
        cl = vc["closures"]
        out["sim_loop_closures"] = {"fewest events": float(min(
            cl.get(f"{a}->{b}", 0) + cl.get(f"{b}->{a}", 0)
            for a, b in (("test2", "test3"), ("test5", "test6"), ("test1", "test5"))))}
    roc = models[PCN].get("roc_2_3")
    if roc is not None:
        out["sim_roc"] = {"AUC - bound": roc["auc"] - (SIM_ROC["auc"] - 0.1)}
    return out
