"""The two head cameras ("eyes"): pinhole views rendered with pybullet's TinyRenderer.

Each eye sits 89 mm ahead of the head-yaw joint, 57 mm to the left or right and 60 mm up, and
looks along the nose direction with a 90-degree horizontal field of view. Frames are rendered
directly at the models' resolution (80 x 45 RGB by default) with ``ER_TINY_RENDERER``, shadows
off and a fixed light from above and behind, so that black, white, grey and coloured surfaces
stay distinct. The robot's own bodies are collision-only, so the eyes never see the head.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from simulation._pb import pybullet


@dataclass(frozen=True)
class CameraConfig:
    """Camera settings: image size, horizontal field of view (deg), clipping planes (m), light."""

    width: int = 80
    height: int = 45
    fov_horizontal: float = 90.0
    near: float = 0.02
    far: float = 20.0
    position: tuple = (0.089, 0.057, 0.060)  # left eye in the head frame; right eye mirrors y
    light_direction: tuple = (-0.4, 0.3, 1.0)
    ambient: float = 0.55
    diffuse: float = 0.55

    def __post_init__(self):
        if int(self.width) < 2 or int(self.height) < 2:
            raise ValueError(f"camera width and height must be >= 2, got {self.width} x "
                             f"{self.height}")
        if not 1.0 < self.fov_horizontal < 179.0:
            raise ValueError(f"fov_horizontal must be in (1, 179) degrees, got "
                             f"{self.fov_horizontal}")

    @property
    def fov_vertical(self) -> float:
        """Vertical field of view (deg) matching the horizontal one and the aspect ratio."""
        half = np.radians(self.fov_horizontal) / 2
        return float(np.degrees(2 * np.arctan(np.tan(half) * self.height / self.width)))

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


class Eyes:
    """Renders the left and right eye views for a head pose."""

    def __init__(self, client: int, config: CameraConfig | None = None):
        p = pybullet()
        self.client = client
        self.cfg = config or CameraConfig()
        c = self.cfg
        self._proj = p.computeProjectionMatrixFOV(c.fov_vertical, c.width / c.height, c.near,
                                                  c.far, physicsClientId=client)
        x, y, z = c.position
        self.offsets = {"left": np.array([x, y, z]), "right": np.array([x, -y, z])}

    def render_one(self, eye_pos, forward, up) -> np.ndarray:
        """One (height, width, 3) uint8 frame from ``eye_pos`` looking along ``forward``."""
        p, c = pybullet(), self.cfg
        view = p.computeViewMatrix(list(eye_pos), list(eye_pos + forward), list(up),
                                   physicsClientId=self.client)
        _, _, rgba, _, _ = p.getCameraImage(
            c.width, c.height, view, self._proj, renderer=p.ER_TINY_RENDERER, shadow=0,
            lightDirection=list(c.light_direction), lightAmbientCoeff=c.ambient,
            lightDiffuseCoeff=c.diffuse, lightSpecularCoeff=0.0,
            flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.client)
        img = np.asarray(rgba, dtype=np.uint8).reshape(c.height, c.width, 4)
        return np.ascontiguousarray(img[..., :3])

    def render(self, head_pos, head_rot) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) frames for the head frame at ``head_pos`` with rotation ``head_rot``."""
        forward, up = head_rot[:, 0], head_rot[:, 2]
        return tuple(self.render_one(head_pos + head_rot @ self.offsets[e], forward, up)
                     for e in ("left", "right"))
