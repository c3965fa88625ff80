"""The simulated WhiskEye robot (pybullet): whiskers, cameras, infrared ring, attention, data suites.

Needs the ``sim`` extra: ``pip install 'multipred[sim]'``. Importing this package is cheap;
pybullet is imported (through :func:`multipred._optional.require`) only when a simulator is
built, so a missing extra gives an ImportError that names it.
"""

from simulation.arenas import Arena, get_arena, physical_arena, sim_arena
from simulation.attention import AttentionConfig
from simulation.cameras import CameraConfig
from simulation.infrared import InfraredConfig
from simulation.recorder import OdometryConfig, WhiskEyeSim
from simulation.whiskers import WhiskerConfig

#: version of what the simulator generates: bump it whenever a change alters the generated data,
#: so that cached data sets (``multipred reproduce`` keys its data stage on it) are regenerated
DATA_VERSION = 3

__all__ = ["DATA_VERSION", "Arena", "AttentionConfig", "CameraConfig", "InfraredConfig",
           "OdometryConfig", "WhiskEyeSim", "WhiskerConfig", "generate_suite", "get_arena", "physical_arena", "sim_arena"]


def generate_suite(*args, **kwargs):
    """Generate a data suite; see :func:`simulation.suites.generate_suite`."""
    from simulation.suites import generate_suite as _generate

    return _generate(*args, **kwargs)
