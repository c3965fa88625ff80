"""Where touch's place information comes from, per test set of a recorded `sim` suite.

For each test set, the raw tactile vectors' rowwise RSA (1 - Pearson representation RDM against
the paper's pose RDM) is split by what the robot was doing and by which part of the pose
distance it follows:

- contact share, and the share of contact samples whose head is nearer an object than a wall;
- mean rho over all samples, over the samples with contact and over those without;
- mean rho of an RSA on the contact samples alone (their own RDMs);
- the same with the pose RDM reduced to position only (rot_scale 0) and to heading only;
- mean rho of the contact samples nearer an object and of those nearer a wall.

Usage::

    PYTHONPATH=$PWD python benchmarks/touch_breakdown.py SUITE_DIR

``SUITE_DIR`` holds ``test1.npz`` ... as written by ``multipred simulate --suite sim`` (or a run's
``stages/data-*`` folder). Raw tactile values are used as recorded (no scaler).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from multipred.analysis.rdm import pose_distance, representation_rdm
from multipred.analysis.rsa import rsa
from simulation.arenas import Arena, sim_arena


def _rho(x, poses, **kw) -> np.ndarray:
    return np.asarray(rsa(representation_rdm(x), pose_distance(poses, **kw), alpha=0.001,
                          n_boot=0).rho)


def breakdown(path: Path) -> dict:
    """The figures above for one recorded set (``.npz`` with poses, tactile, contacts)."""
    arena = sim_arena()
    walls = Arena("walls", "-", arena.boundary, [p for p in arena.pieces if p.role == "wall"])
    objects = Arena("objects", "-", arena.boundary,
                    [p for p in arena.pieces if p.role != "wall"])
    with np.load(path) as d:
        poses, tactile, contacts = d["poses"], d["tactile"].astype(np.float64), d["contacts"]
    touch = contacts.any(axis=1)
    near_object = objects.distance(poses) < walls.distance(poses)
    rho = _rho(tactile, poses)
    tc, pc = tactile[touch], poses[touch]
    return {
        "contact": touch.mean(), "object_share": (near_object & touch).sum() / touch.sum(),
        "rho_all": rho.mean(), "rho_contact": rho[touch].mean(),
        "rho_no_contact": rho[~touch].mean() if (~touch).any() else float("nan"),
        "rho_contact_rdm": _rho(tc, pc).mean(),
        "rho_position_only": _rho(tc, pc, rot_scale=0.0).mean(),
        "rho_heading_only": _rho(tc, pc, trans_scale=0.0).mean(),
        "rho_near_object": rho[touch & near_object].mean(),
        "rho_near_wall": rho[touch & ~near_object].mean(),
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("suite_dir", type=Path)
    args = p.parse_args(argv)
    sets = sorted(args.suite_dir.glob("test*.npz"))
    if not sets:
        raise SystemExit(f"{args.suite_dir}: no test*.npz files")
    cols = ("contact", "object_share", "rho_all", "rho_contact", "rho_no_contact",
            "rho_contact_rdm", "rho_position_only", "rho_heading_only", "rho_near_object",
            "rho_near_wall")
    print("| set | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    for path in sets:
        b = breakdown(path)
        print(f"| {path.stem} | " + " | ".join(f"{b[c]:.3f}" for c in cols) + " |")


if __name__ == "__main__":
    main()
