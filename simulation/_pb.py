"""Lazy access to pybullet (the ``sim`` extra) and a private physics client per simulator."""

from __future__ import annotations

import sys

from multipred._optional import require


def pybullet():
    """The pybullet module, or an ImportError naming ``pip install 'multipred[sim]'``."""
    module = sys.modules.get("pybullet")  # asked for several times a tick: skip the import
    return module if module is not None else require("pybullet", "the WhiskEye simulator")


def connect() -> int:
    """Open a new DIRECT-mode physics client (CPU only, no GUI) and return its id.

    Every simulator object owns one client; nothing here touches pybullet's default client.
    """
    p = pybullet()
    cid = p.connect(p.DIRECT)
    if cid < 0:
        raise RuntimeError("pybullet could not open a DIRECT physics client")
    p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=cid)
    p.setGravity(0, 0, 0, physicsClientId=cid)
    return cid


def disconnect(cid: int) -> None:
    """Close client ``cid`` if it is still open."""
    try:
        p = pybullet()
        if p.isConnected(physicsClientId=cid):
            p.disconnect(physicsClientId=cid)
    except Exception:  # noqa: BLE001, S110 - interpreter shutdown: pybullet may be torn down
        pass
