"""Collision checks with python-fcl: the Panda's links against the environmental constraints
(``collision.ConstraintScene``).

The robot is a set of boxes, one per link, fitted to the URDF's collision meshes in the link
frames (padded by ``collision.link_padding``) and placed by Pinocchio forward kinematics;
link 7's box is fitted in the hand's orientation instead (``BOX_FRAME``): its mesh is a
cylinder with a bump along the hand's y, so the box in its own frame reaches 9 cm ahead of
the hand on a diagonal where the metal reaches 4.4 cm, and a pusher behind a tall object
would have to stand twice as far back as it needs to;
the two finger boxes follow the commanded opening, and a grasped object rides along as a box
in the grasp frame. Boxes rather than meshes: the check runs for every grasp candidate and
every few centiradians of every trajectory, and a box per link costs ~40 us per
configuration while erring on the safe side.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import fcl
import numpy as np
import pybullet_data

from actor_node.collision import Box, ConstraintScene, NamedGeometries, Prism, fcl_transform
from actor_node.kinematics import PANDA_URDF, PandaKinematics
from rearrange_common import config

LINKS = ("panda_link1", "panda_link2", "panda_link3", "panda_link4", "panda_link5",
         "panda_link6", "panda_link7", "panda_hand", "panda_leftfinger", "panda_rightfinger")
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
BOX_FRAME = {"panda_link7": "panda_hand_joint"}
"""Links whose box is fitted in the orientation of the named fixed joint's child (the joint's
rpy, read from the URDF) rather than in the link's own frame."""
FINGER_SIDE = {"panda_leftfinger": 1.0, "panda_rightfinger": -1.0}


def _obj_vertices(path: str) -> np.ndarray:
    """Vertices of a Wavefront OBJ file (the URDF's collision meshes), via Open3D."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    mesh = o3d.io.read_triangle_mesh(path)
    return np.asarray(mesh.vertices)


def _joint_rotation(root: ET.Element, joint: str) -> np.ndarray:
    """The rotation of a URDF joint's origin (its rpy)."""
    from scipy.spatial.transform import Rotation

    el = root.find(f"joint[@name='{joint}']/origin")
    rpy = [float(x) for x in (el.get("rpy", "0 0 0") if el is not None else "0 0 0").split()]
    return Rotation.from_euler("xyz", rpy).as_matrix()


@functools.cache
def link_boxes(urdf: str | None = None
               ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per link: (centre, half extents, rotation) of its collision mesh's box in the link
    frame; the rotation is the identity except for the ``BOX_FRAME`` links."""
    path = urdf or os.path.join(pybullet_data.getDataPath(), PANDA_URDF)
    root = ET.parse(path).getroot()
    out = {}
    for link in root.findall("link"):
        name = link.get("name")
        if name not in LINKS:
            continue
        pts = []
        for col in link.findall("collision"):
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue
            file = os.path.join(os.path.dirname(path), mesh.get("filename").replace(
                "package://", ""))
            v = _obj_vertices(file)
            origin = col.find("origin")
            if origin is not None:
                xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
                rpy = np.array([float(x) for x in origin.get("rpy", "0 0 0").split()])
                from scipy.spatial.transform import Rotation

                v = Rotation.from_euler("xyz", rpy).apply(v) + xyz
            pts.append(v)
        if pts:
            v = np.concatenate(pts)
            R = _joint_rotation(root, BOX_FRAME[name]) if name in BOX_FRAME else np.eye(3)
            local = v @ R  # the vertices in the box's axes
            lo, hi = local.min(axis=0), local.max(axis=0)
            out[name] = (R @ ((lo + hi) / 2.0), (hi - lo) / 2.0, R)
    missing = set(LINKS) - set(out)
    if missing:
        raise RuntimeError(f"{path}: no collision mesh for {sorted(missing)}")
    return out


class RobotCollisionModel:
    """The Panda as FCL boxes at a configuration, with an optional attached object box."""

    def __init__(self, kinematics: PandaKinematics,
                 settings: config.ActorCollision | None = None,
                 grasp: config.ActorGrasp | None = None) -> None:
        self.kin = kinematics
        self.cfg = settings or config.actors().collision
        grasp = grasp or config.actors().grasp
        pad = self.cfg.link_padding
        self.frame_ids = {n: kinematics.model.getFrameId(n) for n in LINKS}
        self.local: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.rotation: dict[str, np.ndarray] = {}
        hand_to_target = kinematics.model.frames[kinematics.frame_id].placement
        target_z = float(hand_to_target.translation[2])
        for name, (centre, half, rotation) in link_boxes().items():
            self.rotation[name] = rotation
            centre, half = centre.copy(), half + pad
            if name in FINGER_SIDE:
                # The measured fingertip reach below the grasp frame (facts), not the mesh's.
                finger_origin = float(kinematics.model.frames[self.frame_ids[name]]
                                      .placement.translation[2])
                tip = target_z - finger_origin + grasp.finger_below_target + pad
                lo, hi = centre[2] - half[2], max(centre[2] + half[2], tip)
                centre[2], half[2] = (lo + hi) / 2.0, (hi - lo) / 2.0
            self.local[name] = (centre, half)
        self.named = NamedGeometries()
        self.objects = {n: self.named.make(n, h) for n, (_, h) in self.local.items()}
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        self.manager.registerObjects(list(self.objects.values()))
        self.manager.setup()
        self._attached: fcl.CollisionObject | None = None
        self._attached_local: np.ndarray | None = None

    def attach(self, shape_in_grasp_frame: Box | Prism | None) -> None:
        """Carry a box or a prism (pose relative to the grasp frame) or drop it (None)."""
        if self._attached is not None:
            self.manager.unregisterObject(self._attached)
            self._attached = None
        if shape_in_grasp_frame is not None:
            self._attached = self.named.make_shape(shape_in_grasp_frame)
            self._attached_local = shape_in_grasp_frame.pose
            self.manager.registerObject(self._attached)
        self.manager.setup()

    def place(self, q, width: float) -> None:
        """Move every box to configuration ``q`` with the fingers ``width`` apart."""
        frames = self.kin.frame_placements(q)
        for name, (centre, _) in self.local.items():
            T = frames[self.frame_ids[name]].homogeneous
            offset = centre.copy()
            if name in FINGER_SIDE:  # each finger slides out by half the opening
                offset[1] += FINGER_SIDE[name] * width / 2.0
            pose = T.copy()
            pose[:3, :3] = T[:3, :3] @ self.rotation[name]
            pose[:3, 3] = T[:3, :3] @ offset + T[:3, 3]
            self.objects[name].setTransform(fcl_transform(pose))
        if self._attached is not None:
            T = frames[self.kin.frame_id].homogeneous @ self._attached_local
            self._attached.setTransform(fcl_transform(T))
        self.manager.update()

    def hand_in_grasp_frame(self, width: float) -> list[Box]:
        """The hand's padded boxes (palm and fingers ``width`` apart) as poses relative to
        the grasp frame: fixed by the hand's geometry, whatever the arm's configuration."""
        q = np.zeros(self.kin.model.nq)  # any configuration: the hand is rigid
        self.place(q, width)
        T_target = self.kin.fk(q).homogeneous
        inv = np.linalg.inv(T_target)
        out = []
        for name in HAND_LINKS:
            obj = self.objects[name]
            T = np.eye(4)
            T[:3, :3] = obj.getRotation()
            T[:3, 3] = obj.getTranslation()
            out.append(Box(name, inv @ T, self.local[name][1]))
        return out

    def link_poses(self) -> dict[str, Box]:
        """The current boxes (for debugging and plots)."""
        out = {}
        for name, obj in self.objects.items():
            T = np.eye(4)
            T[:3, :3] = obj.getRotation()
            T[:3, 3] = obj.getTranslation()
            out[name] = Box(name, T, self.local[name][1])
        return out

    def inside(self, points: np.ndarray, q, width: float, margin: float) -> np.ndarray:
        """Mask of the points within ``margin`` of the robot's link boxes (unpadded) at
        ``q``: the arm's own pixels in a view, which a segmentation may merge with the
        object the hand touches."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        self.place(q, width)
        hit = np.zeros(len(pts), dtype=bool)
        grow = margin - self.cfg.link_padding
        for name, obj in self.objects.items():
            R, t = obj.getRotation(), obj.getTranslation()
            local = (pts - t) @ R
            hit |= np.all(np.abs(local) <= self.local[name][1] + grow, axis=1)
        return hit

    def collision(self, scene: ConstraintScene, q, width: float) -> str | None:
        """'<link> hits <constraint>' at ``q``, or None when clear."""
        self.place(q, width)
        return scene.collide_manager(self.manager, self.named.names)

    def collision_except(self, scene: ConstraintScene, q, width: float,
                         skip: Sequence[str] = HAND_LINKS[1:]) -> str | None:
        """Like ``collision`` but ignoring the ``skip`` parts (by default the fingers, which
        are meant to touch the object being grasped)."""
        self.place(q, width)
        for name, obj in self.objects.items():
            if name in skip:
                continue
            hit = scene.collide_object(obj, self.named.names)
            if hit:
                return hit
        return None

    def path_collision(self, scene: ConstraintScene, qs: Sequence, width: float,
                       skip: Sequence[str] | None = None) -> str | None:
        """First collision along joint-space lines through ``qs`` (every check_step_rad);
        with ``skip``, those parts are ignored (see ``collision_except``)."""
        qs = [np.asarray(q, dtype=float) for q in qs]
        step = self.cfg.check_step_rad

        def check(q):
            if skip is None:
                return self.collision(scene, q, width)
            return self.collision_except(scene, q, width, skip)

        for i, q in enumerate(qs):
            if i == 0:
                hit = check(q)
                if hit:
                    return f"{hit} at waypoint 0"
                continue
            prev = qs[i - 1]
            n = max(1, int(np.ceil(np.abs(q - prev).max() / step)))
            for s in np.linspace(0.0, 1.0, n + 1)[1:]:
                hit = check(prev + s * (q - prev))
                if hit:
                    return f"{hit} between waypoints {i - 1} and {i}"
        return None

    def trajectory_collision(self, scene: ConstraintScene, q: np.ndarray,
                             width: float) -> str | None:
        """First collision along a sampled trajectory (samples thinned to check_step_rad)."""
        keep = [0]
        for i in range(1, len(q)):
            if np.abs(q[i] - q[keep[-1]]).max() >= self.cfg.check_step_rad or i == len(q) - 1:
                keep.append(i)
        for i in keep:
            hit = self.collision(scene, q[i], width)
            if hit:
                return f"{hit} at sample {i}"
        return None
