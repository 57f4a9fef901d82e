# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""StowWorld: one fabric bin on pymunk, with saveable state and stow execution.

Frontal plane: x from the left wall to the right, y up from the floor. The physics runs in
centimetres (pymunk's default slop and bias suit that scale); the API speaks meters and
normalized bin coordinates (y down from the top of the opening), as types.StowIntent does.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import pymunk

from forest_model.geometry import lo_from_state
from forest_model.sim.opening import free_gaps, merge_spans, release_x
from forest_model.sim.planner import sweep_path
from forest_model.sim.protocol import CM, StowOutcome
from forest_model.sim.pymunk.catalogue import BinSpec, ItemSpec
from forest_model.types import StowIntent, StowMode

__all__ = ['CM', 'Item', 'StowOutcome', 'StowWorld', 'PhysicsConfig']

_ITEM_CAT, _WALL_CAT, _PLANK_CAT = 0b001, 0b010, 0b100


@dataclass(frozen=True)
class PhysicsConfig:
    """Physics and actuation settings."""

    dt: float = 1.0 / 120.0
    iterations: int = 12
    damping: float = 0.6  # fraction of velocity kept per second (air, fabric drag)
    settle_max_s: float = 3.0
    settle_min_s: float = 0.25
    rest_energy: float = 20.0  # kinetic energy threshold, kg cm^2 / s^2 (2e-3 J)
    plank_speed: float = 30.0  # cm/s
    plank_force: float = 4.0e4  # kg cm / s^2 (400 N): the plank stalls on a jammed bin
    place_sigma: float = 0.12  # release-x error, fraction of the free width in the box
    angle_sigma_deg: float = 3.0
    fail_tolerance: float = 1.0  # cm outside the opening still counted as inside
    elasticity: float = 0.05  # of every item shape
    soft_stiffness: float = 300.0  # soft items' rotary springs, per kg and cm of piece
    wall_spring: float = 600.0  # stiffness of the fabric walls' springs
    release_gap_cm: float = 0.3  # the item is released this high above the box floor
    plank_friction: float = 0.3


@dataclass
class Item:
    """An item in the world: its spec and its bodies (one, or a chain for soft items)."""

    uid: int
    spec: ItemSpec
    bodies: list[pymunk.Body]
    shapes: list[pymunk.Shape]
    piece_w: float  # cm, width of one piece (soft items: one chain link)
    piece_h: float


def _ignore_gravity(body, gravity, damping, dt):
    pymunk.Body.update_velocity(body, (0.0, 0.0), 1.0, dt)


class StowWorld:
    """A bin and its items; ``snapshot``/``restore`` give plain-data state for closed loop."""

    def __init__(self, bin_spec: BinSpec, *, config: PhysicsConfig = PhysicsConfig()) -> None:
        self.bin = bin_spec
        self.config = config
        self.W = bin_spec.width_m * CM
        self.H = bin_spec.height_m * CM
        self.items: list[Item] = []
        self.next_uid = 1
        self._build_space()

    # ----------------------------------------------------------------- construction
    def _build_space(self) -> None:
        cfg = self.config
        self.space = pymunk.Space()
        self.space.gravity = (0.0, -981.0)
        self.space.iterations = cfg.iterations
        self.space.damping = cfg.damping
        self.space.collision_slop = 0.05
        static = self.space.static_body
        wall_filter = pymunk.ShapeFilter(categories=_WALL_CAT, mask=_ITEM_CAT)
        floor = pymunk.Segment(static, (-20, -1), (self.W + 20, -1), 1.0)
        floor.friction = self.bin.wall_friction + 0.2
        floor.filter = pymunk.ShapeFilter(categories=_WALL_CAT, mask=_ITEM_CAT)
        top = self.H + 15.0
        self.walls: list[pymunk.Body] = []
        shapes: list[pymunk.Shape] = [floor]
        for x, side in ((-1.0, -1), (self.W + 1.0, 1)):
            if self.bin.compliant:
                body = pymunk.Body(2.0, math.inf)
                body.position = (x, top / 2)
                body.velocity_func = _ignore_gravity
                seg = pymunk.Segment(body, (0, -top / 2), (0, top / 2), 1.0)
                groove = pymunk.GrooveJoint(static, body, (x - 3 * side, top / 2),
                                            (x + 3 * side, top / 2), (0, 0))
                spring = pymunk.DampedSpring(static, body, (x + 10 * side, top / 2), (0, 0),
                                             10.0, cfg.wall_spring, 40.0)
                self.space.add(body, groove, spring)
                self.walls.append(body)
            else:
                seg = pymunk.Segment(static, (x, -1), (x, top), 1.0)
            seg.friction = self.bin.wall_friction
            seg.filter = wall_filter
            shapes.append(seg)
        self.space.add(*shapes)

    def add_item(self, spec: ItemSpec, x_m: float, y_m: float, angle: float = 0.0) -> Item:
        """Add an item with its centre at (x_m, y_m) meters (y up from the floor), at rest."""
        uid = self.next_uid
        self.next_uid += 1
        w, h = spec.width_m * CM, spec.height_m * CM
        flt = pymunk.ShapeFilter(group=uid, categories=_ITEM_CAT,
                                 mask=_ITEM_CAT | _WALL_CAT | _PLANK_CAT)
        bodies, shapes = [], []
        if spec.kind == 'round':
            r = w / 2
            body = pymunk.Body(spec.mass_kg, pymunk.moment_for_circle(spec.mass_kg, 0, r))
            shape = pymunk.Circle(body, r)
            bodies, shapes, pw, ph = [body], [shape], w, h
        elif spec.kind == 'soft':
            n = spec.segments
            horizontal = w >= h
            pw, ph = (w / n, h) if horizontal else (w, h / n)
            m = spec.mass_kg / n
            for _ in range(n):
                body = pymunk.Body(m, pymunk.moment_for_box(m, (pw, ph)))
                shape = pymunk.Poly.create_box(body, (pw, ph), radius=0.2)
                bodies.append(body)
                shapes.append(shape)
        else:
            body = pymunk.Body(spec.mass_kg, pymunk.moment_for_box(spec.mass_kg, (w, h)))
            shape = pymunk.Poly.create_box(body, (w, h), radius=0.1)
            bodies, shapes, pw, ph = [body], [shape], w, h
        for s in shapes:
            s.friction = spec.friction
            s.elasticity = self.config.elasticity
            s.filter = flt
        item = Item(uid, spec, bodies, shapes, pw, ph)
        self._pose_item(item, x_m * CM, y_m * CM, angle)
        self.space.add(*bodies, *shapes)
        if spec.kind == 'soft':
            self._add_soft_joints(item)
        self.items.append(item)
        return item

    def _piece_offsets(self, item: Item) -> list[tuple[float, float]]:
        n = len(item.bodies)
        if n == 1:
            return [(0.0, 0.0)]
        w, h = item.spec.width_m * CM, item.spec.height_m * CM
        if w >= h:
            return [(-w / 2 + item.piece_w * (k + 0.5), 0.0) for k in range(n)]
        return [(0.0, -h / 2 + item.piece_h * (k + 0.5)) for k in range(n)]

    def _pose_item(self, item: Item, x: float, y: float, angle: float) -> None:
        c, s = math.cos(angle), math.sin(angle)
        for body, (ox, oy) in zip(item.bodies, self._piece_offsets(item)):
            body.position = (x + c * ox - s * oy, y + s * ox + c * oy)
            body.angle = angle
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            if body.space is not None:
                self.space.reindex_shapes_for_body(body)

    def _add_soft_joints(self, item: Item) -> None:
        horizontal = item.spec.width_m >= item.spec.height_m
        stiff = self.config.soft_stiffness * item.spec.mass_kg * (item.piece_w + item.piece_h)
        for a, b in zip(item.bodies[:-1], item.bodies[1:]):
            half = (item.piece_w / 2, 0.0) if horizontal else (0.0, item.piece_h / 2)
            pivot = pymunk.PivotJoint(a, b, half, (-half[0], -half[1]))
            spring = pymunk.DampedRotarySpring(a, b, 0.0, stiff, stiff * 0.05)
            limit = pymunk.RotaryLimitJoint(a, b, -1.2, 1.2)
            self.space.add(pivot, spring, limit)

    def remove_item(self, item: Item) -> None:
        """Remove an item and its joints."""
        # body.constraints is a set (iterated in an order that differs between processes);
        # remove in the space's own order so the solver sees the same arrays every run.
        mine = {id(c) for body in item.bodies for c in body.constraints}
        for c in [c for c in self.space.constraints if id(c) in mine]:
            self.space.remove(c)
        self.space.remove(*item.bodies, *item.shapes)
        self.items.remove(item)

    # ----------------------------------------------------------------- state
    def snapshot(self) -> dict:
        """Plain-data physical state (JSON-serializable)."""
        def st(b):
            return [float(b.position.x), float(b.position.y), float(b.angle),
                    float(b.velocity.x), float(b.velocity.y), float(b.angular_velocity)]
        return {'bin': {k: (list(v) if isinstance(v, tuple) else v)
                        for k, v in self.bin.__dict__.items()},
                'next_uid': self.next_uid,
                'walls': [st(b) for b in self.walls],
                'items': [{'uid': it.uid, 'spec': it.spec.to_dict(),
                           'bodies': [st(b) for b in it.bodies]} for it in self.items]}

    @classmethod
    def from_snapshot(cls, snap: dict, *, config: PhysicsConfig = PhysicsConfig()) -> StowWorld:
        """Build a world in the state of a snapshot."""
        b = dict(snap['bin'])
        b['color'] = tuple(b['color'])
        world = cls(BinSpec(**b), config=config)
        world.restore(snap)
        return world

    def restore(self, snap: dict) -> None:
        """Reset this world (same bin) to a snapshot; the space is rebuilt deterministically."""
        self.items = []
        self._build_space()
        for body, s in zip(self.walls, snap['walls']):
            body.position, body.angle = (s[0], s[1]), s[2]
            body.velocity, body.angular_velocity = (s[3], s[4]), s[5]
        for rec in snap['items']:
            self.next_uid = rec['uid']
            item = self.add_item(ItemSpec.from_dict(rec['spec']), 0.0, 0.0)
            for body, s in zip(item.bodies, rec['bodies']):
                body.position, body.angle = (s[0], s[1]), s[2]
                body.velocity, body.angular_velocity = (s[3], s[4]), s[5]
        self.next_uid = int(snap['next_uid'])

    # ----------------------------------------------------------------- queries
    def item_extent(self, item: Item) -> tuple[float, float, float, float]:
        """Axis-aligned bounds (x0, y0, x1, y1) in cm."""
        bbs = [s.cache_bb() for s in item.shapes]
        return (min(b.left for b in bbs), min(b.bottom for b in bbs),
                max(b.right for b in bbs), max(b.top for b in bbs))

    def pose(self, item: Item) -> tuple[float, float, float]:
        """Mean position (cm) and mean angle of an item's bodies."""
        xs = [b.position.x for b in item.bodies]
        ys = [b.position.y for b in item.bodies]
        angles = [b.angle for b in item.bodies]
        return float(np.mean(xs)), float(np.mean(ys)), float(np.mean(angles))

    def kinetic_energy(self) -> float:
        return sum(b.kinetic_energy for it in self.items for b in it.bodies)

    def overlaps(self, item: Item) -> bool:
        """True when the item penetrates another item or a wall by more than 0.3 cm."""
        for s in item.shapes:
            for hit in self.space.shape_query(s):
                if hit.shape is not None and hit.shape.filter.group != item.uid and \
                        hit.contact_point_set.points and \
                        min(p.distance for p in hit.contact_point_set.points) < -0.3:
                    return True
        return False

    def occupied_intervals(self, exclude: Item | None = None) -> list[tuple[float, float]]:
        """Merged x-intervals (cm, clipped to the bin) occupied by any item at any height."""
        return merge_spans(((x0, x1) for it in self.items if it is not exclude
                            for x0, _, x1, _ in [self.item_extent(it)]), self.W)

    def free_gaps(self, exclude: Item | None = None) -> list[tuple[float, float]]:
        """Free x-intervals (cm) along the floor axis."""
        return free_gaps(self.occupied_intervals(exclude), self.W)

    # ----------------------------------------------------------------- dynamics
    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.space.step(self.config.dt)

    def settle(self) -> float:
        """Step until the kinetic energy is below the threshold (or max time); return seconds."""
        cfg = self.config
        t, chunk = 0.0, 6
        while t < cfg.settle_max_s:
            self.step(chunk)
            t += chunk * cfg.dt
            if t >= cfg.settle_min_s and self.kinetic_energy() < cfg.rest_energy:
                break
        return t

    def sweep(self, x_from: float, x_to: float, top: float) -> None:
        """Drive a plank (cm) from x_from to x_to at floor level up to height ``top``."""
        cfg = self.config
        ph = max(3.0, top - 0.6)
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = (x_from, 0.6 + ph / 2)
        plank = pymunk.Body(5.0, math.inf)
        plank.position = control.position
        plank.velocity_func = _ignore_gravity
        shape = pymunk.Poly.create_box(plank, (1.0, ph), radius=0.1)
        shape.friction = cfg.plank_friction
        shape.filter = pymunk.ShapeFilter(categories=_PLANK_CAT, mask=_ITEM_CAT)
        joint = pymunk.PivotJoint(control, plank, (0, 0), (0, 0))
        joint.max_force = cfg.plank_force
        joint.error_bias = 0.2 ** 60
        self.space.add(control, plank, shape, joint)
        direction = 1.0 if x_to > x_from else -1.0
        steps = int(abs(x_to - x_from) / cfg.plank_speed / cfg.dt) + 1
        control.velocity = (direction * cfg.plank_speed, 0.0)
        self.step(steps)
        control.velocity = (0.0, 0.0)
        self.step(10)
        # Withdraw the plank towards the camera (out of the plane): just remove it.
        self.space.remove(joint, shape, plank, control)

    def execute(self, intent: StowIntent, spec: ItemSpec, rng: np.random.Generator
                ) -> tuple[StowOutcome, Item]:
        """Run one stow: optional sweep, then insertion at the placement box, then settle."""
        cfg = self.config
        lo_before = lo_from_state(self)
        before = {it.uid: self.pose(it) for it in self.items}
        px1, py1, px2, py2 = intent.placement_box
        if intent.mode == StowMode.SWEEP_INSERT:
            xa, xb, top = sweep_path(intent)
            self.sweep(xa * self.W, xb * self.W, top * self.H)
        mid_sweep = {it.uid: self.pose(it) for it in self.items}
        # Release pose: the robot packs the item against the side of the placement box that
        # faces the nearest neighbour or wall (bookshelf packing), with a small error scaled
        # by the free width of the box.
        w, h = spec.width_m * CM, spec.height_m * CM
        cx = release_x(self.occupied_intervals(), self.W, px1 * self.W, px2 * self.W, w,
                       cfg.place_sigma, rng)
        angle = math.radians(rng.normal(0.0, cfg.angle_sigma_deg))
        y = (1.0 - py2) * self.H + h / 2 + cfg.release_gap_cm
        item = self.add_item(spec, cx / CM, y / CM, angle)
        while self.overlaps(item) and y < self.H + h:
            y += 1.0
            self._pose_item(item, cx, y, angle)
        self.settle()
        lo_after = lo_from_state(self)
        x0, y0, x1, y1 = self.item_extent(item)
        tol = cfg.fail_tolerance
        reason = ''
        if x0 < -tol - 2 or x1 > self.W + tol + 2 or y0 < -tol:
            reason = 'item outside the bin'
        elif y1 > self.H + tol:
            reason = 'item sticks out above the bin'
        for it in self.items:
            if it is not item and not reason:
                ex = self.item_extent(it)
                if ex[3] > self.H + tol:
                    reason = 'a pre-existing item was pushed out of the bin'
        phen = self._phenomena(item, angle, before, mid_sweep, intent)
        moved = phen.pop('_moved')
        return StowOutcome(not reason, reason, item.uid, lo_before, lo_after, phen, moved), item

    def _phenomena(self, item: Item, release_angle: float, before: dict, mid: dict,
                   intent: StowIntent) -> dict:
        moved = tipped = slid = 0
        for it in self.items:
            x, y, a = self.pose(it)
            if it is item:
                da = abs(_wrap(a - release_angle))
                tipped += da > math.radians(30)
                continue
            bx, by, ba = before[it.uid]
            da = abs(_wrap(a - ba))
            dx = abs(x - bx)
            if dx > 2.0 or abs(y - by) > 2.0 or da > math.radians(10):
                moved += 1
            tipped += da > math.radians(30)
            slid += dx > 2.0 and da < math.radians(10)
        sweep_moved = sum(1 for it in self.items
                          if it is not item and abs(mid[it.uid][0] - before[it.uid][0]) > 2.0)
        return {'_moved': moved, 'tipping': tipped > 0, 'sliding': slid > 0,
                'leaning': self._leaning(),
                'multi_shift': intent.mode == StowMode.SWEEP_INSERT and sweep_moved >= 2}

    def _leaning(self) -> bool:
        """Any rigid item tilted by more than 8 degrees that touches another item."""
        for it in self.items:
            if it.spec.kind in ('round', 'soft'):
                continue
            a = abs(_wrap(it.bodies[0].angle)) % (math.pi / 2)
            a = min(a, math.pi / 2 - a)
            if a < math.radians(8):
                continue
            for s in it.shapes:
                for hit in self.space.shape_query(s):
                    g = hit.shape.filter.group if hit.shape is not None else 0
                    if g not in (0, it.uid) and hit.shape.body.body_type == pymunk.Body.DYNAMIC:
                        return True
        return False


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
