# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""BulletWorld: one pod bin in 3D on PyBullet, its items, stow execution and saved states.

Frame (meters): x from the left wall to the right, y into the bin from the open front
(y = 0) to the back wall, z up from the floor. The bin has a floor, a back wall, two side
walls and a retaining band across the open front, held by a constraint of limited force (it
gives when pushed hard). The world owns two physics clients, created here and closed by
:meth:`BulletWorld.close`: the bin's, and the induct station's (a tray the induct camera
looks at); every call names its ``physicsClientId``. The World protocol's
queries (``W``, ``H``, ``free_gaps``) are in centimetres, as the shared planner expects.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import tempfile

import cv2
import numpy as np
import pybullet as pb

from forest_model.geometry import lo_from_state
from forest_model.sim.bullet.appearance import MATERIAL_TEXTURES, fabric_texture, material_texture
from forest_model.sim.bullet.catalogue import BulletBin, BulletItemSpec
from forest_model.sim.bullet.cell import BASE, BulletCell
from forest_model.sim.opening import free_gaps, merge_spans, release_x
from forest_model.sim.planner import sweep_path
from forest_model.sim.protocol import CM, StowOutcome
from forest_model.types import StowIntent, StowMode

__all__ = ['BulletItem', 'BulletPhysics', 'BulletWorld']

#: Where the induct station's tray lies (in the station's own physics client).
INDUCT_ORIGIN = (0.0, 0.0, 0.0)
#: How far behind the tray's centre the side camera's backdrop stands (m).
INDUCT_BACKDROP_M = 0.45
#: Collision groups: items collide with everything; the plank and the band with items only.
_ITEM_GROUP, _PLANK_GROUP, _BAND_GROUP = 0b0001, 0b0100, 0b1000


@dataclass(frozen=True)
class BulletPhysics:
    """Stepping and settling of the bullet world."""

    dt: float = 1.0 / 240.0
    solver_iterations: int = 30
    settle_max_s: float = 2.5
    settle_min_s: float = 0.3
    rest_speed: float = 0.01  # m/s, every item's
    rest_spin: float = 0.2  # rad/s
    plank_force: float = 150.0  # N: the plank stalls on a jammed bin
    fail_tolerance_cm: float = 1.0
    front_tolerance_cm: float = 2.0  # an item may stick out of the front this much


@dataclass
class BulletItem:
    """An item in the world: its spec, its body, and its hull points per link (local)."""

    uid: int
    spec: BulletItemSpec
    body: int
    hull: list[np.ndarray]  # per link (base first): (P, 3) points in the link's COM frame


def _box_hull(hx: float, hy: float, hz: float) -> np.ndarray:
    return np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1)
                     for sz in (-1, 1)], np.float64)  # (8, 3)


def _cylinder_hull(r: float, half: float, axis: int) -> np.ndarray:
    t = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    ring = np.stack([r * np.cos(t), r * np.sin(t)], 1)  # (16, 2)
    pts = []
    for s in (-half, half):
        p = np.insert(ring, axis, s, axis=1)  # the axis coordinate at +-half
        pts.append(p)
    return np.concatenate(pts)  # (32, 3)


_Y_AXIS_CYLINDER = pb.getQuaternionFromEuler((math.pi / 2, 0.0, 0.0))  # z axis -> y axis


class BulletWorld:
    """A bin and its items on its own PyBullet client; ``snapshot`` / ``restore`` in memory."""

    def __init__(self, bin_spec: BulletBin, cell: BulletCell = BASE, *,
                 physics: BulletPhysics = BulletPhysics()) -> None:
        self.bin = bin_spec
        self.cell = cell
        self.physics = physics
        self.W = bin_spec.width_m * CM
        self.H = bin_spec.height_m * CM
        self.D = bin_spec.depth_m
        self.items: list[BulletItem] = []
        self.next_uid = 1
        self.client = pb.connect(pb.DIRECT)
        c = self.client
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(fixedTimeStep=physics.dt,
                                     numSolverIterations=physics.solver_iterations,
                                     deterministicOverlappingPairs=1, physicsClientId=c)
        self.station = pb.connect(pb.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix='forest-bullet-')
        self.textures = {}
        for m in MATERIAL_TEXTURES:
            path = self._write_texture(f'{m}.png', material_texture(m))
            for client in (c, self.station):
                self.textures[client, m] = pb.loadTexture(path, physicsClientId=client)
        self.fabric = pb.loadTexture(self._write_texture('fabric_bin.png', fabric_texture(
            int(sum(bin_spec.color)) + int(bin_spec.width_m * 1e4))), physicsClientId=c)
        self._build_bin()

    # ----------------------------------------------------------------- construction
    def _write_texture(self, name: str, rgb: np.ndarray) -> str:
        path = Path(self._tmp.name) / name
        cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        return str(path)

    def _static_box(self, half: tuple[float, float, float], pos: tuple[float, float, float],
                    rgb: tuple[int, int, int], friction: float, texture: int | None = None,
                    client: int | None = None) -> int:
        c = self.client if client is None else client
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half,
                                   rgbaColor=[v / 255 for v in rgb] + [1.0], physicsClientId=c)
        body = pb.createMultiBody(0.0, col, vis, pos, physicsClientId=c)
        pb.changeDynamics(body, -1, lateralFriction=friction, restitution=0.05,
                          physicsClientId=c)
        if texture is not None:
            pb.changeVisualShape(body, -1, textureUniqueId=texture, physicsClientId=c)
        return body

    def _build_bin(self) -> None:
        c, W, H, D = self.client, self.bin.width_m, self.bin.height_m, self.D
        color = self.bin.color
        floor = tuple(int(v * 0.8) for v in color)
        self.walls = [
            self._static_box((W / 2 + 0.03, D / 2 + 0.03, 0.01), (W / 2, D / 2, -0.01), floor,
                             0.5, self.fabric),
            self._static_box((W / 2 + 0.03, 0.01, H / 2 + 0.05), (W / 2, D + 0.01, H / 2),
                             color, 0.5, self.fabric),
            self._static_box((0.01, D / 2 + 0.03, H / 2 + 0.05), (-0.01, D / 2, H / 2),
                             color, 0.4, self.fabric),
            self._static_box((0.01, D / 2 + 0.03, H / 2 + 0.05), (W + 0.01, D / 2, H / 2),
                             color, 0.4, self.fabric),
        ]
        # The retaining band: a 12 mm elastic strip across the front, held in place by a
        # constraint that gives above band_force newtons.
        half = (W / 2, 0.004, 0.006)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half,
                                   rgbaColor=[0.12, 0.12, 0.14, 1.0], physicsClientId=c)
        pos = (W / 2, 0.004, self.bin.band_height_m)
        self.band = pb.createMultiBody(0.3, col, vis, pos, physicsClientId=c)
        pb.changeDynamics(self.band, -1, lateralFriction=0.3, physicsClientId=c)
        pb.setCollisionFilterGroupMask(self.band, -1, _BAND_GROUP, _ITEM_GROUP,
                                       physicsClientId=c)
        self._band_pin = pb.createConstraint(self.band, -1, -1, -1, pb.JOINT_FIXED, (0, 0, 0),
                                             (0, 0, 0), pos, physicsClientId=c)
        pb.changeConstraint(self._band_pin, maxForce=self.cell.band_force, physicsClientId=c)
        # The induct station's tray.
        ox, oy, oz = INDUCT_ORIGIN
        self.tray = self._static_box((0.5, 0.5, 0.005), (ox, oy, oz - 0.005),
                                     self.cell.tray_rgb, 0.5, client=self.station)
        # The side camera's backdrop: a wall of the tray's colour behind the item, out of
        # the top camera's view.
        self._static_box((0.5, 0.005, 0.5), (ox, oy + INDUCT_BACKDROP_M, oz), self.cell.tray_rgb,
                         0.5, client=self.station)

    def make_body(self, spec: BulletItemSpec, pos: tuple[float, float, float],
                  orn: tuple[float, float, float, float], client: int | None = None
                  ) -> tuple[int, list[np.ndarray]]:
        """A body of the item at ``pos`` (its centre), textured by its material, in the
        bin's client (default) or the induct station's."""
        c = self.client if client is None else client
        w, h, d = spec.width_m, spec.height_m, spec.depth_m
        rgba = [v / 255 for v in spec.color] + [1.0]
        tex = self.textures[c, spec.material]
        if spec.kind == 'soft':
            return self._make_chain(spec, pos, orn, rgba, tex, c)
        if spec.kind == 'cylinder':
            kw = dict(radius=w / 2, collisionFrameOrientation=_Y_AXIS_CYLINDER)
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, height=d, physicsClientId=c, **kw)
            vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=w / 2, length=d,
                                       visualFrameOrientation=_Y_AXIS_CYLINDER,
                                       rgbaColor=rgba, physicsClientId=c)
            hull = _cylinder_hull(w / 2, d / 2, axis=1)
        elif spec.kind == 'bottle':
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=w / 2, height=h,
                                          physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=w / 2, length=h,
                                       rgbaColor=rgba, physicsClientId=c)
            hull = _cylinder_hull(w / 2, h / 2, axis=2)
        else:
            half = (w / 2, d / 2, h / 2)
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba,
                                       physicsClientId=c)
            hull = _box_hull(*half)
        body = pb.createMultiBody(spec.mass_kg, col, vis, pos, orn, physicsClientId=c)
        pb.changeDynamics(body, -1, lateralFriction=spec.friction,
                          restitution=spec.restitution, rollingFriction=0.0005,
                          spinningFriction=0.001, linearDamping=0.05, angularDamping=0.05,
                          physicsClientId=c)
        pb.changeVisualShape(body, -1, textureUniqueId=tex, physicsClientId=c)
        return body, [hull]

    def _make_chain(self, spec: BulletItemSpec, pos, orn, rgba, tex, c: int
                    ) -> tuple[int, list[np.ndarray]]:
        """A soft item: ``segments`` boxes along its long frontal axis, hinged about the
        depth axis, each hinge a position motor of limited torque (it sags under load)."""
        n = spec.segments
        w, h, d = spec.width_m, spec.height_m, spec.depth_m
        along = 0 if w >= h else 2  # chain axis: x (across) or z (upright)
        length = (w, h)[along == 2]
        piece = length / n
        half = [w / 2, d / 2, h / 2]
        half[along] = piece / 2
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba,
                                   physicsClientId=c)
        m = max(spec.mass_kg / n, 0.04)  # lighter pieces make the solver unstable
        step = [0.0, 0.0, 0.0]
        step[along] = piece
        # The base is the first piece; its centre sits at -length/2 + piece/2 along the axis.
        offset = np.zeros(3)
        offset[along] = -length / 2 + piece / 2
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        base_pos = np.asarray(pos) + rot @ offset
        body = pb.createMultiBody(
            m, col, vis, base_pos.tolist(), orn,
            linkMasses=[m] * (n - 1), linkCollisionShapeIndices=[col] * (n - 1),
            linkVisualShapeIndices=[vis] * (n - 1), linkPositions=[step] * (n - 1),
            linkOrientations=[(0, 0, 0, 1)] * (n - 1),
            linkInertialFramePositions=[(0, 0, 0)] * (n - 1),
            linkInertialFrameOrientations=[(0, 0, 0, 1)] * (n - 1),
            linkParentIndices=list(range(n - 1)), linkJointTypes=[pb.JOINT_REVOLUTE] * (n - 1),
            linkJointAxis=[(0, 1, 0)] * (n - 1), physicsClientId=c)
        torque = self.cell.soft_stiffness * spec.mass_kg
        for j in range(-1, n - 1):
            pb.changeDynamics(body, j, lateralFriction=spec.friction,
                              restitution=spec.restitution, linearDamping=0.4,
                              angularDamping=0.4, jointDamping=0.02, maxJointVelocity=8.0,
                              physicsClientId=c)
            pb.changeVisualShape(body, j, textureUniqueId=tex, physicsClientId=c)
        pb.setJointMotorControlArray(body, list(range(n - 1)), pb.POSITION_CONTROL,
                                     targetPositions=[0.0] * (n - 1),
                                     forces=[torque] * (n - 1), positionGains=[0.3] * (n - 1),
                                     physicsClientId=c)
        for j in range(n - 1):  # hinges bend at most 70 degrees
            pb.changeDynamics(body, j, jointLowerLimit=-1.2, jointUpperLimit=1.2,
                              physicsClientId=c)
        # The hinge between two pieces lies at the pieces' centres; pieces do not collide
        # with their neighbours (a multibody's adjacent links never do).
        return body, [_box_hull(*half)] * n

    def add_item(self, spec: BulletItemSpec, pos: tuple[float, float, float],
                 orn: tuple[float, float, float, float] = (0, 0, 0, 1)) -> BulletItem:
        """Add an item with its centre at ``pos`` (m), at rest."""
        body, hull = self.make_body(spec, pos, orn)
        item = BulletItem(self.next_uid, spec, body, hull)
        self.next_uid += 1
        self.items.append(item)
        return item

    def remove_item(self, item: BulletItem) -> None:
        pb.removeBody(item.body, physicsClientId=self.client)
        self.items.remove(item)

    def close(self) -> None:
        """Disconnect the physics client and remove the texture files."""
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            pb.disconnect(physicsClientId=self.station)
            self.client = self.station = -1
        self._tmp.cleanup()

    # ----------------------------------------------------------------- state
    def snapshot(self) -> dict:
        """The in-memory physics state (pybullet saveState) and the item list."""
        return {'state': pb.saveState(physicsClientId=self.client), 'items': list(self.items),
                'next_uid': self.next_uid}

    def restore(self, snap: dict) -> None:
        """Back to a snapshot of this world: later items are removed, then the state loads."""
        keep = {id(it) for it in snap['items']}
        for it in [it for it in self.items if id(it) not in keep]:
            self.remove_item(it)
        self.items = list(snap['items'])
        self.next_uid = int(snap['next_uid'])
        pb.restoreState(stateId=snap['state'], physicsClientId=self.client)

    # ----------------------------------------------------------------- queries
    def link_poses(self, item: BulletItem) -> list[tuple[np.ndarray, np.ndarray]]:
        """(position (3,), rotation (3, 3)) of every link's centre, base first."""
        c = self.client
        pos, orn = pb.getBasePositionAndOrientation(item.body, physicsClientId=c)
        out = [(np.asarray(pos), np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3))]
        n = len(item.hull) - 1
        if n:
            for st in pb.getLinkStates(item.body, list(range(n)), physicsClientId=c):
                out.append((np.asarray(st[0]),
                            np.array(pb.getMatrixFromQuaternion(st[1])).reshape(3, 3)))
        return out

    def points(self, item: BulletItem) -> np.ndarray:
        """(P, 3) hull points of the item in the world frame (m)."""
        return np.concatenate([hull @ rot.T + pos
                               for hull, (pos, rot) in zip(item.hull, self.link_poses(item))])

    def extent(self, item: BulletItem) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo (3,), hi (3,)) in meters."""
        pts = self.points(item)
        return pts.min(axis=0), pts.max(axis=0)

    def pose(self, item: BulletItem) -> tuple[np.ndarray, np.ndarray]:
        """Base position (3,) and rotation (3, 3)."""
        return self.link_poses(item)[0]

    def occupied_intervals(self, exclude: BulletItem | None = None
                           ) -> list[tuple[float, float]]:
        """Merged x-intervals (cm, clipped to the bin) occupied by any item at any height."""
        return merge_spans(((lo[0] * CM, hi[0] * CM) for it in self.items if it is not exclude
                            for lo, hi in [self.extent(it)]), self.W)

    def free_gaps(self, exclude: BulletItem | None = None) -> list[tuple[float, float]]:
        """Free x-intervals (cm) along the opening."""
        return free_gaps(self.occupied_intervals(exclude), self.W)

    def overlaps(self, body: int, margin: float = 0.003) -> bool:
        """True when ``body`` penetrates another item, a wall or the band by > margin (m)."""
        c = self.client
        others = [it.body for it in self.items if it.body != body] + self.walls + [self.band]
        for other in others:
            for pt in pb.getClosestPoints(body, other, 0.0, physicsClientId=c):
                if pt[8] < -margin:
                    return True
        return False

    def _at_rest(self) -> bool:
        c, ph = self.client, self.physics
        for it in self.items:
            v, w = pb.getBaseVelocity(it.body, physicsClientId=c)
            if max(abs(x) for x in v) > ph.rest_speed or max(abs(x) for x in w) > ph.rest_spin:
                return False
        return True

    # ----------------------------------------------------------------- dynamics
    def step(self, n: int = 1) -> None:
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)

    def settle(self, max_s: float | None = None) -> float:
        """Step until every item is at rest (or the time is up); return seconds."""
        ph = self.physics
        limit = ph.settle_max_s if max_s is None else max_s
        t, chunk = 0.0, 12
        while t < limit:
            self.step(chunk)
            t += chunk * ph.dt
            if t >= ph.settle_min_s and self._at_rest():
                break
        return t

    def sweep(self, x_from: float, x_to: float, top: float) -> None:
        """Drive a plank (m) from x_from to x_to along the floor, up to height ``top``; it
        reaches from just behind the band to near the back wall, then withdraws."""
        c, ph = self.client, self.physics
        plank_h = max(0.03, top - 0.006)
        half = (0.005, 0.42 * self.D, plank_h / 2)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        pos = [x_from, 0.5 * self.D + 0.01, 0.006 + plank_h / 2]
        plank = pb.createMultiBody(1.0, col, -1, pos, physicsClientId=c)
        pb.changeDynamics(plank, -1, lateralFriction=self.cell.plank_friction,
                          physicsClientId=c)
        pb.setCollisionFilterGroupMask(plank, -1, _PLANK_GROUP, _ITEM_GROUP, physicsClientId=c)
        pin = pb.createConstraint(plank, -1, -1, -1, pb.JOINT_FIXED, (0, 0, 0), (0, 0, 0), pos,
                                  physicsClientId=c)
        speed = self.cell.plank_speed
        steps = int(abs(x_to - x_from) / speed / ph.dt) + 1
        direction = 1.0 if x_to > x_from else -1.0
        for k in range(1, steps + 1):
            pos[0] = x_from + direction * min(k * speed * ph.dt, abs(x_to - x_from))
            pb.changeConstraint(pin, jointChildPivot=pos, maxForce=ph.plank_force,
                                physicsClientId=c)
            self.step()
        self.step(10)
        pb.removeConstraint(pin, physicsClientId=c)
        pb.removeBody(plank, physicsClientId=c)

    def execute(self, intent: StowIntent, spec: BulletItemSpec, rng: np.random.Generator
                ) -> tuple[StowOutcome, BulletItem]:
        """Run one stow: optional sweep, then the release at the placement box, then settle.

        The end-effector carries the item upright through the opening above the band,
        pushes it back to the back wall and releases it packed against the side of the
        placement box that faces the nearest neighbour or wall, with an error in x (a
        fraction of the box's free width), in depth, in its angle in the frontal plane and
        in its tilt towards the camera. Fragile items are set down (release height / 4).
        """
        cell = self.cell
        lo_before = lo_from_state(self)
        before = {it.uid: self.pose(it) for it in self.items}
        px1, py1, px2, py2 = intent.placement_box
        if intent.mode == StowMode.SWEEP_INSERT:
            xa, xb, top = sweep_path(intent)
            # The plank stays 1 cm off the walls.
            xa, xb = (float(np.clip(v * self.bin.width_m, 0.01, self.bin.width_m - 0.01))
                      for v in (xa, xb))
            self.sweep(xa, xb, top * self.bin.height_m)
        mid_sweep = {it.uid: self.pose(it)[0] for it in self.items}
        w, h, d = spec.width_m, spec.height_m, spec.depth_m
        cx = release_x(self.occupied_intervals(), self.W, px1 * self.W, px2 * self.W, w * CM,
                       cell.place_sigma, rng)
        angle = math.radians(rng.normal(0.0, cell.angle_sigma_deg))
        tilt = math.radians(rng.normal(0.0, cell.tilt_sigma_deg))
        depth_err = abs(rng.normal(0.0, cell.depth_sigma_m))
        gap = cell.release_gap_cm / CM * (0.25 if spec.props.fragile else 1.0)
        y = max(self.D - d / 2 - 0.004 - depth_err, d / 2 + 0.01)
        z = (1.0 - py2) * self.bin.height_m + h / 2 + gap
        # Euler (about x: tilt towards the camera, about y: angle in the frontal plane).
        orn = pb.getQuaternionFromEuler((tilt, -angle, 0.0))
        item = self.add_item(spec, (cx / CM, y, z), orn)
        c = self.client
        while self.overlaps(item.body, 0.0005) and z < self.bin.height_m + h:
            z += 0.005
            pb.resetBasePositionAndOrientation(item.body, (cx / CM, y, z), orn,
                                               physicsClientId=c)
        self.settle()
        lo_after = lo_from_state(self)
        reason = self._failure(item)
        phen = self._phenomena(item, orn, before, mid_sweep, intent)
        moved = phen.pop('_moved')
        return StowOutcome(not reason, reason, item.uid, lo_before, lo_after, phen,
                                 moved), item

    def _failure(self, item: BulletItem) -> str:
        tol = self.physics.fail_tolerance_cm / CM
        front = self.physics.front_tolerance_cm / CM
        lo, hi = self.extent(item)
        if lo[2] < -tol - 0.02 or lo[1] < -0.05 or lo[0] < -tol - 0.02 \
                or hi[0] > self.bin.width_m + tol + 0.02:
            return 'item outside the bin'
        if hi[2] > self.bin.height_m + tol:
            return 'item sticks out above the bin'
        if lo[1] < -front:
            return 'item sticks out of the front'
        for it in self.items:
            if it is item:
                continue
            lo, hi = self.extent(it)
            if hi[2] > self.bin.height_m + tol or lo[1] < -front or lo[2] < -tol - 0.02:
                return 'a pre-existing item was pushed out of the bin'
        return ''

    def _phenomena(self, item: BulletItem, release_orn, before: dict, mid: dict,
                   intent: StowIntent) -> dict:
        moved = tipped = slid = 0
        release = np.array(pb.getMatrixFromQuaternion(release_orn)).reshape(3, 3)
        for it in self.items:
            pos, rot = self.pose(it)
            if it is item:
                tipped += _angle_between(rot, release) > math.radians(30)
                continue
            bpos, brot = before[it.uid]
            da = _angle_between(rot, brot)
            dx = abs(pos[0] - bpos[0])
            if dx > 0.02 or abs(pos[2] - bpos[2]) > 0.02 or da > math.radians(10):
                moved += 1
            tipped += da > math.radians(30)
            slid += dx > 0.02 and da < math.radians(10)
        sweep_moved = sum(1 for it in self.items
                          if it is not item and abs(mid[it.uid][0] - before[it.uid][0][0]) > 0.02)
        return {'_moved': moved, 'tipping': tipped > 0, 'sliding': slid > 0,
                'leaning': self._leaning(),
                'multi_shift': intent.mode == StowMode.SWEEP_INSERT and sweep_moved >= 2}

    def _leaning(self) -> bool:
        """Any rigid item off its faces by more than 8 degrees that touches another item."""
        c = self.client
        bodies = {it.body for it in self.items}
        for it in self.items:
            if it.spec.kind in ('soft', 'cylinder'):
                continue
            _, rot = self.pose(it)
            up = np.abs(rot[2])  # world z in the item's axes
            if math.degrees(math.acos(min(1.0, float(up.max())))) < 8:
                continue
            for pt in pb.getContactPoints(bodyA=it.body, physicsClientId=c):
                if pt[2] in bodies and pt[2] != it.body:
                    return True
        return False


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle (rad) between two rotation matrices."""
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(math.acos(float(np.clip(cos, -1.0, 1.0))))
