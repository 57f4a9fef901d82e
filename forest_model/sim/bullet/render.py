# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The bullet cell's two cameras, rendered by PyBullet's software renderer (TinyRenderer).

Bin camera: a perspective camera in front of the bin, above the opening's centre, looking
into it. Its image is rectified (a homography) to the bag contract's view of the opening:
the vertical plane ``RECTIFY_DEPTH_M`` in front of the back wall, from the left wall to the
right (x) and from the top of the opening down to the floor (y). Things nearer the camera
than that plane appear larger and things behind it smaller, as in a real cell's rectified
image; items hide each other in depth. The masks are the renderer's segmentation buffer,
warped with the same homography.

Induct cameras: an orthographic camera looking straight down at the item on a uniform tray,
at ``cell.induct_px_per_m`` pixels per meter (``sim.bullet.cell.INDUCT_PX_PER_M``): it sees
the item's top face (width x depth), not the face the bin camera sees (width x height). The
side camera (cells with ``side_camera``) looks at the item from the bin camera's side, at the
same scale, against a backdrop of the tray's colour: it sees the face that will face the bin
camera.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pybullet as pb

from forest_model.sim.bullet.catalogue import BulletItemSpec
from forest_model.sim.bullet.cell import BulletCell
from forest_model.sim.bullet.world import INDUCT_ORIGIN, BulletWorld
from forest_model.sim.opening import number_labels

__all__ = ['RECTIFY_DEPTH_M', 'bin_camera', 'render_bin', 'render_induct', 'render_induct_side']

#: The rectified plane's distance in front of the back wall (m): where the front faces of
#: the items mostly are.
RECTIFY_DEPTH_M = 0.15
_OVERSAMPLE = 3


def _gl(m) -> np.ndarray:
    return np.asarray(m, np.float64).reshape(4, 4).T  # pybullet matrices are column-major


def bin_camera(world: BulletWorld, cell: BulletCell, out_h: int
               ) -> tuple[list[float], list[float], int, int, np.ndarray]:
    """The bin camera: view and projection matrices, render size, and the (4, 2) pixel
    coordinates of the rectified plane's corners (top-left, top-right, bottom-right,
    bottom-left) in the rendered image."""
    W, H, D = world.bin.width_m, world.bin.height_m, world.bin.depth_m
    y_r = max(D - RECTIFY_DEPTH_M, 0.05)
    eye = (W / 2, -cell.camera_distance_m, H / 2 + cell.camera_elevation * H)
    target = (W / 2, y_r, H / 2)
    view = pb.computeViewMatrix(eye, target, (0, 0, 1))
    corners = np.array([[0, y_r, H, 1], [W, y_r, H, 1], [W, y_r, 0, 1], [0, y_r, 0, 1]],
                       np.float64)  # (4, 4) homogeneous world points
    cam = corners @ _gl(view).T  # (4, 4) camera frame, looking down -z
    tan_y = float(np.max(np.abs(cam[:, 1] / cam[:, 2]))) * 1.08
    tan_x = float(np.max(np.abs(cam[:, 0] / cam[:, 2]))) * 1.08
    fov = math.degrees(2 * math.atan(tan_y))
    aspect = tan_x / tan_y
    proj = pb.computeProjectionMatrixFOV(fov, aspect, 0.05, 4.0)
    rh = max(int(out_h) * _OVERSAMPLE, 96)
    rw = max(int(round(rh * aspect)), 8)
    clip = cam @ _gl(proj).T  # (4, 4)
    ndc = clip[:, :2] / clip[:, 3:4]
    px = np.stack([(ndc[:, 0] + 1) / 2 * rw, (1 - ndc[:, 1]) / 2 * rh], 1)  # pixel edges
    return list(view), list(proj), rw, rh, px


def render_bin(world: BulletWorld, height_px: int, rng: np.random.Generator,
               textures: dict | None = None, cell: BulletCell | None = None
               ) -> tuple[np.ndarray, np.ndarray, dict[int, int]]:
    """Render the bin camera, rectified to the opening.

    :param rng: image-specific randomness: light, noise and the label numbering.
    :returns: rgb (H, W, 3) uint8, labels (H, W) uint16, uid -> label of visible items.
    """
    cell = cell or world.cell
    h = int(height_px)
    w = max(int(round(world.bin.width_m / world.bin.height_m * h)), 1)
    view, proj, rw, rh, src = bin_camera(world, cell, h)
    light = np.array([0.4, -1.0, 1.6]) + rng.uniform(-cell.light_jitter, cell.light_jitter, 3)
    _, _, rgba, _, seg = pb.getCameraImage(
        rw, rh, view, proj, renderer=pb.ER_TINY_RENDERER, lightDirection=light.tolist(),
        lightColor=(1, 1, 1), lightAmbientCoeff=cell.ambient, lightDiffuseCoeff=0.6,
        lightSpecularCoeff=0.15, shadow=1, physicsClientId=world.client)
    rgb = np.asarray(rgba, np.uint8).reshape(rh, rw, 4)[..., :3]
    seg = np.asarray(seg, np.int64).reshape(rh, rw)
    # Rectify at the oversampled size, then reduce (area for colour, centre for labels).
    big_w, big_h = w * _OVERSAMPLE, h * _OVERSAMPLE
    dst = np.array([[0, 0], [big_w, 0], [big_w, big_h], [0, big_h]], np.float32) - 0.5
    hom = cv2.getPerspectiveTransform((src - 0.5).astype(np.float32), dst)
    rect = cv2.warpPerspective(rgb, hom, (big_w, big_h), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)
    owner_of = {it.body: it.uid for it in world.items}
    lut_keys = np.array(sorted(owner_of), np.int64)
    uid_seg = np.zeros_like(seg)
    if len(lut_keys):
        idx = np.searchsorted(lut_keys, seg)
        hit = (idx < len(lut_keys)) & (lut_keys[np.minimum(idx, len(lut_keys) - 1)] == seg)
        uid_seg[hit] = np.array([owner_of[k] for k in lut_keys])[idx[hit]]
    owner = cv2.warpPerspective(uid_seg.astype(np.float32), hom, (big_w, big_h),
                                flags=cv2.INTER_NEAREST, borderValue=0).astype(np.intp)
    small = cv2.resize(rect, (w, h), interpolation=cv2.INTER_AREA)
    owner = owner[_OVERSAMPLE // 2::_OVERSAMPLE, _OVERSAMPLE // 2::_OVERSAMPLE][:h, :w]
    lit = small.astype(np.float64) * rng.uniform(*cell.gain)
    lit += rng.normal(0, cell.noise_sigma, lit.shape)
    out = np.clip(lit, 0, 255).astype(np.uint8)
    labels, label_of = number_labels(owner, rng)
    return out, labels, label_of


def _ortho(left: float, right: float, bottom: float, top: float, near: float, far: float
           ) -> list[float]:
    m = np.array([[2 / (right - left), 0, 0, -(right + left) / (right - left)],
                  [0, 2 / (top - bottom), 0, -(top + bottom) / (top - bottom)],
                  [0, 0, -2 / (far - near), -(far + near) / (far - near)],
                  [0, 0, 0, 1]], np.float64)
    return m.T.ravel().tolist()  # column-major, as pybullet takes it


def render_induct(world: BulletWorld, spec: BulletItemSpec, rng: np.random.Generator,
                  cell: BulletCell | None = None) -> np.ndarray:
    """The item, upright as it will be stowed, seen from straight above on the tray."""
    return _render_station(world, spec, rng, cell or world.cell, side=False)


def render_induct_side(world: BulletWorld, spec: BulletItemSpec, rng: np.random.Generator,
                       cell: BulletCell | None = None) -> np.ndarray:
    """The item, upright as it will be stowed, seen from the bin camera's side (image right
    = +x, up = +z): the face that will face the bin camera, width x height."""
    return _render_station(world, spec, rng, cell or world.cell, side=True)


def _render_station(world: BulletWorld, spec: BulletItemSpec, rng: np.random.Generator,
                    cell: BulletCell, side: bool) -> np.ndarray:
    px_m = cell.induct_px_per_m
    margin = 12
    w_px = max(int(round(spec.width_m * px_m)), 1) + 2 * margin
    across = spec.height_m if side else spec.depth_m
    h_px = max(int(round(across * px_m)), 1) + 2 * margin
    ox, oy, oz = INDUCT_ORIGIN
    station = world.station
    body, _ = world.make_body(spec, (ox, oy, oz + spec.height_m / 2 + 0.001), (0, 0, 0, 1),
                              client=station)
    try:
        half_w, half_h = w_px / px_m / 2, h_px / px_m / 2
        if side:   # from -y towards +y, centred on the item's front face
            zc = oz + spec.height_m / 2
            view = pb.computeViewMatrix((ox, oy - 1.0, zc), (ox, oy, zc), (0, 0, 1))
            light = (0.2, -1.0, 0.3)
        else:      # image right = +x, up = +y (the item's depth axis: its back edge at the top)
            view = pb.computeViewMatrix((ox, oy, oz + 1.0), (ox, oy, oz), (0, 1, 0))
            light = (0.2, 0.3, 1.0)
        proj = _ortho(-half_w, half_w, -half_h, half_h, 0.1, 2.0)
        _, _, rgba, _, _ = pb.getCameraImage(
            w_px, h_px, view, proj, renderer=pb.ER_TINY_RENDERER,
            lightDirection=light, lightAmbientCoeff=0.6, lightDiffuseCoeff=0.5,
            lightSpecularCoeff=0.1, shadow=0, physicsClientId=station)
    finally:
        pb.removeBody(body, physicsClientId=station)
    img = np.asarray(rgba, np.uint8).reshape(h_px, w_px, 4)[..., :3].astype(np.float32)
    img += rng.normal(0, cell.induct_noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)
