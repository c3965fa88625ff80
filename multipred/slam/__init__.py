"""A RatSLAM back-end: pose cells, view cells and an experience map over any representation.

::

    from multipred.slam import RatSLAM
    slam = RatSLAM(view_threshold=0.1)
    for z, odo in zip(Z, dataset.odometry):      # representations and cumulative odometry
        r = slam.step(z, odo)                    # r.pose, r.is_loop_closure, r.experience
    slam.trajectory()                            # (n, 3), every step in the map as it stands now

It takes arrays and knows no model: the views can be MultiPredNet's joint representations under
any drop-out condition, a JMVAE's, image templates or anything else. The pose-cell update runs
as Numba kernels when Numba is usable and otherwise in plain NumPy (the same arithmetic), so the
NumPy-only runtime (:mod:`multipred.runtime`) runs it too. ``docs/slam.md`` gives the design,
every parameter with its unit and default, and the measurements.
"""

from multipred.slam.experience import ExperienceMap
from multipred.slam.posecells import PoseCells
from multipred.slam.ratslam import RatSLAM, SLAMStep

__all__ = ["ExperienceMap", "PoseCells", "RatSLAM", "SLAMStep"]
