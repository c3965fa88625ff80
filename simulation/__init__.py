"""The simulated WhiskEye robot (pybullet): whiskers, cameras, attention behaviour, data suites.

Needs the ``sim`` extra: ``pip install 'multipred[sim]'``.
"""
