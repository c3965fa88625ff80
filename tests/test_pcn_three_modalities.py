"""MultiPredNet with three modalities (different depths) against the float64 oracle of
``test_pcn_oracle``: training, and inference from every non-empty subset."""

from itertools import combinations

import numpy as np
import pytest

from multipred import MultiPredNet
from tests.test_pcn_oracle import oracle_fit, oracle_infer, rel

MODS = {"visual": [9, 5], "tactile": [6], "range": [5, 4, 3]}
RATES_C = {"visual": 0.01, "tactile": 0.03, "range": 0.02, "latent": 0.02}
RATES_W = {"visual": 0.004, "tactile": 0.01, "range": 0.006, "latent": 0.005}


def problem(n, seed=0):
    rng = np.random.default_rng(seed)
    return {"visual": rng.uniform(0, 1, (n, 12)), "tactile": rng.uniform(0, 1, (n, 7)),
            "range": rng.uniform(0, 1, (n, 4))}


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_three_modalities_train_and_infer_like_the_oracle(backend):
    X = problem(13)
    net = MultiPredNet(MODS, latent=3, cause_lr=RATES_C, weight_lr=RATES_W, dtype="float64",
                       seed=4, backend=backend)
    net.initialize({m: a.shape[1] for m, a in X.items()})
    W0 = {m: [w.copy() for w in ws] for m, ws in net.weights.items()}
    Wz0 = {m: w.copy() for m, w in net.latent_weights.items()}
    net.fit(X, epochs=2, batch_size=4, inference_steps=3, shuffle=False, progress=False)
    W, Wz, _, _ = oracle_fit(X, W0, Wz0, RATES_C, RATES_W, 2, 4, 3, [np.arange(13)] * 2)
    for m, sizes in MODS.items():
        assert len(net.weights[m]) == len(sizes)
        for l in range(len(sizes)):
            assert rel(net.weights[m][l], W[m][l]) < 1e-9
        assert rel(net.latent_weights[m], Wz[m]) < 1e-9
    assert rel(net.weights["range"][2], W0["range"][2]) > 1e-4  # the weights really moved
    n_crit = sum(len(s) for s in MODS.values()) + len(MODS)
    subsets = [s for k in (1, 2, 3) for s in combinations(MODS, k)]
    seen = []
    for present in subsets:  # all 7 drop-out conditions, 12 updates each (tol=0: no early stop)
        Z = net.transform({m: X[m][:5] for m in present}, max_iter=12, tol=0)
        Zo, it = oracle_infer({m: X[m][:5] for m in MODS}, net.weights, net.latent_weights,
                              RATES_C, np.zeros(n_crit), 12, present)
        assert np.all(it == 12)
        assert rel(Z, Zo) < 1e-9, present
        seen.append(Z)
    assert all(rel(Z, seen[-1]) > 1e-6 for Z in seen[:-1])  # each condition is another problem
