"""Grasp candidates sampled on an object's shape-completed points (paper Sec. IV-D, after
Lou et al. 2022), and the voxel grids the Grasp Stability Predictor scores them on.

A candidate is a pose of the grasp frame (panda_grasptarget: z the approach, y the closing
axis, x the palm normal) and the opening it needs. Each one starts at a completed surface
point: the approach runs against the outward normal there, tilted towards vertical to at
most ``grasp.max_tilt_deg`` (top-down on a top face, tilted on rims and curved sides); the
frame goes ``grasp.depth`` into the object; the closing axis is the footprint's narrow side
give or take ``yaw_jitter_deg`` (a share of candidates take any yaw); and the frame is
centred between the points the fingers would meet, because the Panda's coupled fingers close
symmetrically and an off-centre grasp would shove the object. Candidates whose object slice
is wider than the usable opening, or that hold nothing between the fingers, are dropped.
What remains varies in how central, deep, tilted and aligned it is: the GSP tells good from
bad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from actor_node import pointcloud as pc
from rearrange_common import config, rotations

FINGER_HALF_DEPTH = 0.01
"""Half the fingers' pad size along the palm normal (x): the slice a grasp closes on."""
ALIGNED_SHARE = 0.25
"""Share of candidates closing exactly across the footprint's narrow side."""
TRIES_PER_CANDIDATE = 20
"""Sampling gives up after this many draws per candidate asked for. With the closing axis at
an arbitrary yaw, about one draw in four fits the gripper across a 6 x 16 cm box (the cheap
width test rejects the rest before the hand's sweep is checked); 6 left a tall box with 16
of 30 candidates."""
FINGER_LENGTH = 0.045
"""Reach of the finger pads along the approach, from the fingertips back towards the palm."""


@dataclass(frozen=True)
class GraspCandidate:
    """A grasp: 4x4 pose of the grasp frame in the base frame, the object's width between
    the fingers, and how it was made (for the model card and debugging)."""

    pose: np.ndarray
    width: float
    depth: float
    tilt: float  # rad from vertical
    score: float = math.nan

    @property
    def position(self) -> np.ndarray:
        return self.pose[:3, 3]

    @property
    def approach(self) -> np.ndarray:
        return self.pose[:3, 2]

    @property
    def closing(self) -> np.ndarray:
        return self.pose[:3, 1]

    def flipped(self) -> GraspCandidate:
        """The same grasp with the hand turned by pi about the approach (fingers swap)."""
        T = self.pose.copy()
        T[:3, 0] *= -1.0
        T[:3, 1] *= -1.0
        return GraspCandidate(T, self.width, self.depth, self.tilt, self.score)

    def with_score(self, score: float) -> GraspCandidate:
        return GraspCandidate(self.pose, self.width, self.depth, self.tilt, float(score))


def frame_from(approach: np.ndarray, closing_hint: np.ndarray, origin: np.ndarray
               ) -> np.ndarray | None:
    """Grasp frame with z = approach and y as close to ``closing_hint`` as z allows; the
    palm normal x points away from the robot base where the choice is free (the hand's
    comfortable side), None if the hint is parallel to the approach."""
    z = approach / np.linalg.norm(approach)
    y = closing_hint - (closing_hint @ z) * z
    norm = np.linalg.norm(y)
    if norm < 1e-6:
        return None
    y /= norm
    x = np.cross(y, z)
    radial = np.array([origin[0], origin[1], 0.0])
    if x @ radial < 0:
        x, y = -x, -y
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T


def _tilted(direction: np.ndarray, max_tilt: float) -> tuple[np.ndarray, float]:
    """The approach (pointing into the object) tilted at most ``max_tilt`` from straight
    down, keeping its azimuth; returns (unit approach, tilt)."""
    d = direction / np.linalg.norm(direction)
    tilt = math.acos(float(np.clip(-d[2], -1.0, 1.0)))
    if tilt <= max_tilt:
        return d, tilt
    horizontal = d[:2]
    norm = np.linalg.norm(horizontal)
    h = horizontal / norm if norm > 1e-9 else np.array([1.0, 0.0])
    t = max_tilt
    return np.array([h[0] * math.sin(t), h[1] * math.sin(t), -math.cos(t)]), t


def sample_candidates(est: pc.ObjectEstimate, completed: np.ndarray,
                      rng: np.random.Generator, n: int | None = None,
                      settings: config.ActorGrasp | None = None,
                      gripper: config.Gripper | None = None,
                      keep: Callable[[np.ndarray, float], bool] | None = None
                      ) -> list[GraspCandidate]:
    """Up to ``n`` candidates on the completed points of one object (see module doc);
    ``keep(pose, width)``, if given, must accept each one (the hand's way in, say)."""
    cfg = settings or config.actors().grasp
    grip = gripper or config.cell().gripper
    n = n or cfg.candidates
    max_width = grip.usable_width - grip.grasp_margin
    max_tilt = math.radians(cfg.max_tilt_deg)
    jitter = math.radians(cfg.yaw_jitter_deg)
    nrm = pc.normals(completed, est.centre)
    # Sample surface points that face up at least somewhat (the hand comes from above),
    # most of them on top faces: on a tall object the sides are out of the hand's reach.
    upward = np.flatnonzero(nrm[:, 2] > -0.2)
    tops = np.flatnonzero(nrm[:, 2] > 0.7)
    if len(upward) == 0:
        return []
    out: list[GraspCandidate] = []
    tries = 0
    while len(out) < n and tries < TRIES_PER_CANDIDATE * n:
        tries += 1
        pool = tops if len(tops) and rng.random() < cfg.top_face_share else upward
        i = int(pool[rng.integers(len(pool))])
        approach, tilt = _tilted(-nrm[i], max_tilt)
        u = rng.random()
        if u < cfg.random_yaw_fraction:
            yaw = rng.uniform(-math.pi, math.pi)
        elif u < cfg.random_yaw_fraction + ALIGNED_SHARE:
            yaw = est.narrow_yaw  # exactly across the narrow side: the least width
        else:
            yaw = est.narrow_yaw + rng.uniform(-jitter, jitter)
        hint = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        depth = float(rng.uniform(*cfg.depth))
        origin = completed[i] + approach * depth
        T = frame_from(approach, hint, origin)
        if T is None:
            continue
        centred = _centre_on_slice(T, completed, max_width, cfg.finger_below_target)
        if centred is None:
            continue
        T, width = centred
        # Fingertips must stay above the support: do not waste a candidate on it.
        tips = T[:3, 3] + T[:3, 2] * cfg.finger_below_target
        if tips[2] < est.bottom + cfg.support_clearance:
            continue
        if keep is not None and not keep(T, width):
            continue
        out.append(GraspCandidate(T, width, depth, tilt))
    return out


def _centre_on_slice(T: np.ndarray, points: np.ndarray, max_width: float, grasp_tip: float
                     ) -> tuple[np.ndarray, float] | None:
    """Shift the frame along its closing axis to the middle of the points the finger pads
    would meet; (new pose, width) or None if nothing is between them or it is too wide."""
    local = (points - T[:3, 3]) @ T[:3, :3]
    inside = (np.abs(local[:, 0]) <= FINGER_HALF_DEPTH) \
        & (local[:, 2] <= grasp_tip) & (local[:, 2] >= grasp_tip - FINGER_LENGTH) \
        & (np.abs(local[:, 1]) <= 0.06)
    if inside.sum() < 5:
        return None
    ys = local[inside, 1]
    lo, hi = float(ys.min()), float(ys.max())
    width = hi - lo
    if width > max_width or width < 0.005:
        return None
    shifted = T.copy()
    shifted[:3, 3] = T[:3, 3] + T[:3, 1] * (lo + hi) / 2.0
    return shifted, width


def lever_about_closing(pose: np.ndarray, point: np.ndarray) -> float:
    """The horizontal distance (m) of ``point`` from the grasp's closing line (through the
    grasp frame's origin along its y): gravity's lever about the axis the two pads can only
    hold by friction."""
    y = np.array([pose[0, 1], pose[1, 1]])
    norm = float(np.linalg.norm(y))
    d = np.asarray(point, dtype=float)[:2] - pose[:2, 3]
    if norm < 1e-9:  # a vertical closing line: the lever is the whole horizontal offset
        return float(np.linalg.norm(d))
    y /= norm
    return float(abs(d[0] * y[1] - d[1] * y[0]))


def gsp_input(candidate_pose: np.ndarray, observed: np.ndarray, completed: np.ndarray,
              grid: int, extent: float) -> np.ndarray:
    """(2, grid, grid, grid) float32: occupancy of the observed and of the completed points
    in the candidate's grasp frame (the GSP's view of the grasp)."""
    R, t = candidate_pose[:3, :3], candidate_pose[:3, 3]
    return np.stack([pc.voxelize((observed - t) @ R, grid, extent),
                     pc.voxelize((completed - t) @ R, grid, extent)])


CARRY_PAD = 0.005
"""The carried object's outline reaches this far past its footprint and top."""
CARRY_BOTTOM_GAP = 0.012
"""... and leaves out its lowest part, so that setting it down on its support is no collision."""


OUTLINE_SIDES = 32
"""Sides of the carried outline: 11.25 degrees apart, it reaches at most 0.5 % of a round
object's radius past the true outline (0.4 mm on a bowl), and a collision check against a
32-vertex prism costs little more than one against a box."""


def footprint_outline(est: pc.ObjectEstimate, pad: float = CARRY_PAD) -> np.ndarray:
    """(OUTLINE_SIDES, 2) convex outline of the object's footprint about its centre
    (``est.xy``), grown by ``pad``: the polygon of the tangents, in ``OUTLINE_SIDES``
    directions starting along the footprint rectangle's axes, to its points and to their
    reflection through the centre (the side the camera does not see, as
    ``pointcloud.complete`` mirrors it). It contains the padded hull of those points and lies
    inside the padded rectangle (symmetric about the same centre), whose sides it keeps, and
    cuts the rectangle's corners off a round object (a bowl's reach 3 cm past its rim on the
    diagonals)."""
    xy = est.points[:, :2] - est.xy
    start = math.atan2(est.axes[1, 0], est.axes[0, 0])
    angles = start + np.arange(OUTLINE_SIDES) * (2.0 * math.pi / OUTLINE_SIDES)
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    reach = (xy @ u.T).max(axis=0)
    reach = np.maximum(reach, np.roll(reach, OUTLINE_SIDES // 2)) + pad  # and the reflection
    nxt = np.roll(np.arange(OUTLINE_SIDES), -1)
    # each vertex: where the tangent in one direction meets the next one's
    det = u[:, 0] * u[nxt, 1] - u[:, 1] * u[nxt, 0]
    x = (reach * u[nxt, 1] - reach[nxt] * u[:, 1]) / det
    y = (u[:, 0] * reach[nxt] - u[nxt, 0] * reach) / det
    return np.column_stack([x, y])


def carried_outline(est: pc.ObjectEstimate, centre_xy: np.ndarray, yaw: float,
                    pad: float = CARRY_PAD, outline: np.ndarray | None = None) -> np.ndarray:
    """(K, 2) the carried object's footprint outline with its centre at ``centre_xy``,
    turned by ``yaw``: where ``object_prism_in_grasp`` stands once placed. ``outline``:
    ``footprint_outline(est, pad)`` where the caller has it already (a goal test over many
    spots and turns computes it once)."""
    R = rotations.planar(yaw)
    if outline is None:
        outline = footprint_outline(est, pad)
    return np.asarray(centre_xy, dtype=float)[:2] + outline @ R.T


def object_prism_in_grasp(candidate_pose: np.ndarray, est: pc.ObjectEstimate,
                          pad: float = CARRY_PAD, bottom_gap: float = CARRY_BOTTOM_GAP):
    """The object as a prism (its footprint outline x height) in the grasp frame, for
    collision checks while it is carried. Its lowest ``bottom_gap`` is left out, so that
    setting the object down on its support (flat, checked before) is not a collision."""
    from actor_node.collision import Prism

    lo, hi = est.bottom + bottom_gap, est.top + pad
    T = np.eye(4)
    T[:3, 3] = [est.xy[0], est.xy[1], (lo + hi) / 2.0]
    local = np.linalg.inv(candidate_pose) @ T
    return Prism("grasped object", local, footprint_outline(est, pad),
                 max(hi - lo, 0.002) / 2.0)
