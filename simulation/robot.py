"""The WhiskEye robot as built here: omnidirectional base, 3-DOF neck, head; kinematic motion.

Geometry (metres, radians; base frame: x forward, y left, z up, origin on the floor under the
base centre):

* base: upright cylinder, radius 0.23 (0.46 m across), 0.42 m high (Robotino with its PC);
* neck: lift joint at (0.10, 0, 0.080) tilting the neck column forward (0..70 deg); a 0.247 m
  column to the pitch joint (z = 0.327 with lift 0), which tilts the upper link back (0..120 deg);
  a 0.100 m upper link to the yaw joint (z = 0.427 with lift 0), turning the head (-90..+90 deg).
  With ``pitch == lift`` the yaw axis is vertical and the head level; the default posture
  (lift = pitch = 0.6 rad) puts the yaw joint 0.239 m ahead of the base centre, 0.384 m up;
* head (frame at the yaw joint, x = nose direction): a 0.16 x 0.23 x 0.23 m skull from
  x = -0.07 to 0.09 and a 0.09 m snout (0.08 wide, 0.14 high) reaching x = 0.18 (the nose).

The base moves kinematically: every proposed configuration is collision-checked against the
world (base and head, with a clearance) and refused if it would touch anything, so the robot
never passes through walls or objects. The robot's bodies are collision-only (invisible to the
cameras) and are filtered out of the whisker rays.
"""

from __future__ import annotations

import math
import struct
from dataclasses import asdict, dataclass

import numpy as np

from simulation._kernels import pieces_within
from simulation._pb import pybullet

ROBOT_GROUP = 2   # collision filter group of the robot's bodies
WORLD_MASK = 1    # rays only see group 1 (the world)


@dataclass(frozen=True)
class RobotGeometry:
    """Dimensions of the built robot (see the module docstring)."""

    base_radius: float = 0.23
    base_height: float = 0.42
    lift_joint: tuple = (0.10, 0.0, 0.080)
    column: float = 0.247
    upper_link: float = 0.100
    skull: tuple = (-0.07, 0.09, 0.23, 0.23)   # x from, x to, width, height
    snout: tuple = (0.09, 0.18, 0.08, 0.14, -0.01)  # x from, x to, width, height, z centre
    lift_range: tuple = (0.0, np.radians(70))
    pitch_range: tuple = (0.0, np.radians(120))
    yaw_range: tuple = (-np.radians(90), np.radians(90))

    @property
    def nose(self) -> float:
        """Distance of the nose (snout tip) ahead of the yaw joint."""
        return self.snout[1]

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def neck_kinematics(geom: RobotGeometry, lift: float, pitch: float, yaw: float):
    """Yaw-joint position and head rotation in the base frame for the neck angles."""
    lx, ly, lz = geom.lift_joint
    pitch_pos = np.array([lx + geom.column * np.sin(lift), ly, lz + geom.column * np.cos(lift)])
    tilt = lift - pitch  # tilt of the upper link (0 = vertical)
    yaw_pos = pitch_pos + geom.upper_link * np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    return yaw_pos, rot_y(tilt) @ rot_z(yaw)


class Robot:
    """The robot's configuration, forward kinematics and collision-checked motion.

    Parameters
    ----------
    client : int
        The pybullet client (owned by the simulator).
    world : int
        Body id of the static world to check against.
    geometry : RobotGeometry, optional
    clearance : float
        Minimum distance (m) kept between the robot and the world.
    arena : simulation.arenas.Arena, optional
        The arena ``world`` was built from. With it, a configuration whose base and head are
        provably far from every piece (:meth:`~simulation.arenas.Arena.clearance_bound`) is
        accepted without asking pybullet, which gives the same answer.
    """

    def __init__(self, client: int, world: int, geometry: RobotGeometry | None = None, *,
                 clearance: float = 0.01, lift: float = 0.6, arena=None):
        self.client, self.world = client, world
        self.geom = geometry or RobotGeometry()
        self.clearance = float(clearance)
        self.arena = arena
        g = self.geom
        x0, x1, w, h = g.skull
        sx0, sx1, sw, sh, sz = g.snout
        corners = [(x, y, z) for x in (x0, x1) for y in (-w / 2, w / 2) for z in (-h / 2, h / 2)]
        corners += [(x, y, z) for x in (sx0, sx1) for y in (-sw / 2, sw / 2)
                    for z in (sz - sh / 2, sz + sh / 2)]
        # head and base are certainly clear when their centres are this far from every piece
        self._free_head = float(np.max(np.linalg.norm(corners, axis=1))) + self.clearance + 0.01
        self._free_base = g.base_radius + self.clearance + 0.01
        self.x = self.y = self.theta = 0.0
        self.lift = self.pitch = float(lift)
        self.yaw = 0.0
        self._placed = self._wanted = None  # pose of the bodies in pybullet / asked for
        self._neck_key = self._head_key = None  # the kept neck and head transforms' keys
        self._make_bodies()

    def _make_bodies(self):
        p, g, c = pybullet(), self.geom, self.client
        base_shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=g.base_radius,
                                            height=g.base_height - 0.02, physicsClientId=c)
        self.base_body = p.createMultiBody(0, base_shape, -1, [0, 0, g.base_height / 2 + 0.01],
                                           physicsClientId=c)
        x0, x1, w, h = g.skull
        sx0, sx1, sw, sh, sz = g.snout
        head_shape = p.createCollisionShapeArray(
            [p.GEOM_BOX, p.GEOM_BOX],
            halfExtents=[[(x1 - x0) / 2, w / 2, h / 2], [(sx1 - sx0) / 2, sw / 2, sh / 2]],
            collisionFramePositions=[[(x0 + x1) / 2, 0, 0], [(sx0 + sx1) / 2, 0, sz]],
            physicsClientId=c)
        self.head_body = p.createMultiBody(0, head_shape, -1, [0, 0, 1], physicsClientId=c)
        for body in (self.base_body, self.head_body):
            p.setCollisionFilterGroupMask(body, -1, ROBOT_GROUP, WORLD_MASK, physicsClientId=c)

    # -- kinematics ---------------------------------------------------------------------------
    def _neck_now(self):
        """Base-frame yaw-joint position and head tilt of the current posture (kept)."""
        key = (self.lift, self.pitch)
        if self._neck_key != key:
            self._neck_key = key
            self._neck = neck_kinematics(self.geom, self.lift, self.pitch, 0.0)
        return self._neck

    def head_transform(self, x=None, y=None, theta=None, yaw=None):
        """World position and rotation (3 x 3) of the head frame for a configuration.

        The last result is remembered (each tick asks for the same configuration several
        times); the arrays returned are read-only.
        """
        if x is None:
            x = self.x
        if y is None:
            y = self.y
        if theta is None:
            theta = self.theta
        if yaw is None:
            yaw = self.yaw
        full = (x, y, theta, yaw, self.lift, self.pitch)
        if full == self._head_key:
            return self._head
        pos_b, rot_tilt = self._neck_now()
        rb = rot_z(theta)
        pos, rot = np.array([x, y, 0.0]) + rb @ pos_b, rb @ rot_tilt @ rot_z(yaw)
        pos.setflags(write=False)
        rot.setflags(write=False)
        self._head_key, self._head = full, (pos, rot)
        return pos, rot

    @property
    def neck_reach(self) -> float:
        """Horizontal distance from the base centre to the yaw joint in the current posture."""
        return float(self._neck_now()[0][0])

    def head_pose(self) -> np.ndarray:
        """(x, y, heading) of the head: yaw-joint position and the nose direction."""
        pos, rot = self.head_transform()
        return np.array([pos[0], pos[1], math.atan2(rot[1, 0], rot[0, 0])])

    def base_pose(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])

    # -- collision-checked motion ---------------------------------------------------------------
    def _place(self, x, y, theta, yaw):
        """Put the bodies at a configuration (nothing to do when they stand there already)."""
        placed = _PLACED.pack(x, y, theta, yaw, self.lift, self.pitch)  # bit-exact key
        if placed == self._placed:
            return
        self._placed = placed
        p, c = pybullet(), self.client
        p.resetBasePositionAndOrientation(
            self.base_body, [x, y, self.geom.base_height / 2 + 0.01],
            p.getQuaternionFromEuler([0, 0, theta]), physicsClientId=c)
        pos, rot = self.head_transform(x, y, theta, yaw)
        quat = _quat_from_matrix(rot)
        p.resetBasePositionAndOrientation(self.head_body, pos.tolist(), quat, physicsClientId=c)

    def sync(self) -> None:
        """Put the bodies where the last :meth:`collides`, :meth:`reset` or :meth:`move` left
        them.

        Those place the bodies in pybullet only when a distance query needs them there (a
        configuration that the arena proves clear is not placed), so call this before
        anything else reads the bodies' poses from pybullet.
        """
        if self._wanted is not None:
            self._place(*self._wanted)

    def collides(self, x, y, theta, yaw) -> bool:
        """True if the configuration comes closer than ``clearance`` to the world.

        With the ``arena``, pybullet is asked only about the pieces within the base's or the
        head's bounding radius plus the clearance and a centimetre (exact 2-D distances): the
        others cannot be that close, so the answer is the same as for the whole world.
        """
        self._wanted = (x, y, theta, yaw)
        if self.arena is not None and self.arena.clearance_bound_at(x, y) > self._free_base:
            pos = self.head_transform(x, y, theta, yaw)[0]
            if self.arena.clearance_bound_at(pos[0], pos[1]) > self._free_head:
                return False
        self._place(x, y, theta, yaw)
        p, c = pybullet(), self.client
        if self.arena is None:
            for body in (self.base_body, self.head_body):
                if p.getClosestPoints(body, self.world, self.clearance, physicsClientId=c):
                    return True
            return False
        # only the pieces that may come within the clearance are asked about (a query of the
        # whole world runs the narrow phase on every piece)
        table = self.arena.piece_table()
        pos = self.head_transform(x, y, theta, yaw)[0]
        for body, (bx, by), free in ((self.base_body, (x, y), self._free_base),
                                     (self.head_body, (pos[0], pos[1]), self._free_head)):
            for link in pieces_within(float(bx), float(by), free, *table).tolist():
                if p.getClosestPoints(body, self.world, self.clearance, linkIndexB=link,
                                      physicsClientId=c):
                    return True
        return False

    def reset(self, x, y, theta, yaw=0.0):
        """Put the robot at a pose; ValueError if that pose touches the world."""
        if self.collides(x, y, theta, yaw):
            raise ValueError(f"start pose ({x:.3f}, {y:.3f}, {theta:.3f}) puts the robot inside "
                             "or against a wall or object; choose a free start pose")
        self.x, self.y, self.theta, self.yaw = float(x), float(y), float(theta), float(yaw)

    def move(self, x, y, theta, yaw) -> bool:
        """Go to the proposed configuration, or the best collision-free part of the step.

        Tries the full step, then translation only, rotation only, and each axis alone (so the
        robot slides along walls), then, if wedged, the same translation turned by up to 180
        degrees (a bumper reflex). Returns True when the full step was taken.
        """
        lo, hi = self.geom.yaw_range
        yaw = lo if yaw < lo else hi if yaw > hi else float(yaw)
        x0, y0, t0, w0 = self.x, self.y, self.theta, self.yaw
        options = [(x, y, theta, yaw), (x, y, t0, w0), (x0, y0, theta, yaw),
                   (x, y0, t0, w0), (x0, y, t0, w0), (x0, y0, t0, yaw)]
        for k, cfg in enumerate(options):
            if cfg == (x0, y0, t0, w0):
                continue
            if not self.collides(*cfg):
                self.x, self.y, self.theta, self.yaw = (float(v) for v in cfg)
                return k == 0
        step = math.hypot(x - x0, y - y0)
        if step > 1e-6:  # wedged: a bumper reflex, the free direction closest to the wanted one
            heading = math.atan2(y - y0, x - x0)
            for turn in (0.79, -0.79, 1.57, -1.57, 2.36, -2.36, 3.14):
                a = heading + turn
                cfg = (x0 + step * math.cos(a), y0 + step * math.sin(a), t0, w0)
                if not self.collides(*cfg):
                    self.x, self.y = cfg[0], cfg[1]
                    return False
        self._wanted = (x0, y0, t0, w0)
        return False


#: the bits of a placed configuration (x, y, theta, yaw, lift, pitch)
_PLACED = struct.Struct("6d")


def _quat_from_matrix(r: np.ndarray) -> list[float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s]
    return [float(v) for v in q]
