"""The training dataset's format (docs/dataset.md): writing a group, reading groups and pairs.

A group is one object set in one constraint layout, rendered in several configurations, so
any two of its images form a start/goal pair with the same objects and constraints. Each group
is one ``.npz`` file (written atomically, so generation can resume by skipping finished
files) holding the images as PNG bytes, the ground truth, the per-object ingredients of the
heterogeneous graph (visible-point centroids, extents, pixel counts, packed 32^3 voxel
grids), the constraint point sets from the empty scene, and the expert's labelled pairs.

Voxel grids are derived from points by ``object_voxels`` / ``constraint_voxels`` only, which
call the perception package's fixed-scale voxelisation so training sees what the running
system computes; the stored depth and masks allow regenerating them if that changes.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from perception_node import geometry as pgeom
from rearrange_common import config

DATASET_VERSION = 1
GROUPS_DIR = "groups"
PAIRS_FILE = "pairs.jsonl"
CARD_JSON, CARD_MD = "card.json", "card.md"
GRID = 32
VOXEL_BYTES = GRID ** 3 // 8
# Mask PNG labels: which ground-truth element a pixel shows.
MASK_NONE, MASK_OBJECT0, MASK_CONSTRAINT0, MASK_OTHER, MASK_ROBOT = 0, 1, 100, 254, 255
IMAGE_KINDS = ("color", "depth", "mask")


def pack_voxels(occupancy: np.ndarray) -> np.ndarray:
    """(32, 32, 32) bool -> 4096 bytes (numpy bit order, C order of i, j, k)."""
    return np.packbits(np.asarray(occupancy, dtype=bool).reshape(-1))


def unpack_voxels(packed: np.ndarray) -> np.ndarray:
    """(..., 4096) uint8 -> (..., 32, 32, 32) bool."""
    packed = np.asarray(packed, dtype=np.uint8)
    bits = np.unpackbits(packed, axis=-1)[..., :GRID ** 3]
    return bits.reshape(*packed.shape[:-1], GRID, GRID, GRID).astype(bool)


def object_voxels(points: np.ndarray, base_z: float | None) -> pgeom.VoxelGrid:
    """An object's 32^3 grid from its base-frame points: the perception package's 2.5-D
    solid in the fixed metric cube (perception.yaml geometry.object_grid_side_m)."""
    g = config.perception().geometry
    return pgeom.solid_grid(points, g.object_grid_side_m, g.grid, base_z=base_z)


def constraint_voxels(points: np.ndarray) -> pgeom.VoxelGrid:
    """A constraint's 32^3 occupancy over perception.yaml constraints.grid_side_m."""
    c = config.perception()
    return pgeom.cloud_grid(points, c.constraints.grid_side_m, c.geometry.grid)


def encode_png(image: np.ndarray, level: int) -> bytes:
    """Lossless PNG (colour given as RGB, stored as PNG's own RGB)."""
    img = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, level])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def decode_png(data: np.ndarray, color: bool) -> np.ndarray:
    img = cv2.imdecode(np.asarray(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError("corrupt PNG in dataset group")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if color else img


def write_group(path: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write one group atomically (a half-written file never looks finished)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **arrays)
    os.replace(tmp, path)


def group_path(root: Path, index: int) -> Path:
    return Path(root) / GROUPS_DIR / f"g{index:05d}.npz"


def is_finished(path: Path) -> bool:
    """A group file that exists and opens with a readable meta of this version."""
    try:
        with np.load(path) as data:
            return json.loads(str(data["meta"]))["version"] == DATASET_VERSION
    except (OSError, KeyError, ValueError, EOFError):
        return False


@dataclass
class PairSample:
    """Everything one training example needs, by ground-truth object index (the start and
    goal object i are the same object: correspondence is the identity)."""

    group: int
    index: int
    start: int
    goal: int
    object_ids: list[str]
    start_voxels: np.ndarray  # (N, 32, 32, 32) bool
    goal_voxels: np.ndarray
    start_location: np.ndarray  # (N, 3) centroid of the visible points, base frame
    goal_location: np.ndarray
    constraint_voxels: np.ndarray  # (C, 32, 32, 32) bool
    constraint_location: np.ndarray  # (C, 3)
    correspondence: np.ndarray  # (N,) goal index of each current object
    select: np.ndarray  # (N,) 1 = first object of an optimal sequence (all ties)
    push: np.ndarray  # (N,) 1 = push, 0 = pick-place (action to its goal)
    at_goal: np.ndarray  # (N,) already within tau
    cost: float
    lower_bound: float


class Group:
    """One group file, loaded lazily (only the arrays asked for are decompressed)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._npz = np.load(self.path)
        self.meta: dict = json.loads(str(self._npz["meta"]))
        if self.meta.get("version") != DATASET_VERSION:
            raise ValueError(f"{self.path}: dataset version {self.meta.get('version')} "
                             f"(this reader knows {DATASET_VERSION})")
        self._cache: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._cache:
            self._cache[key] = self._npz[key]
        return self._cache[key]

    def close(self) -> None:
        self._npz.close()

    @property
    def n_images(self) -> int:
        return int(self.meta["images"])

    @property
    def n_pairs(self) -> int:
        return int(len(self["pair"]))

    @property
    def object_ids(self) -> list[str]:
        return list(self.meta["object_ids"])

    def image(self, k: int) -> dict[str, np.ndarray]:
        """Colour (H, W, 3) uint8, depth (H, W) float32 metres, mask (H, W) uint8 labels of
        image k; k = n_images is the empty scene."""
        offsets, data = self["png_offsets"], self["png"]
        out = {}
        for j, kind in enumerate(IMAGE_KINDS):
            a, b = offsets[3 * k + j], offsets[3 * k + j + 1]
            img = decode_png(data[a:b], color=kind == "color")
            out[kind] = img.astype(np.float32) / 1000.0 if kind == "depth" else img
        return out

    def plans(self) -> list[list[dict]]:
        return json.loads(str(self["plans"]))

    def pair(self, p: int) -> PairSample:
        a, b = (int(v) for v in self["pair"][p])
        vox = self["voxels"]
        return PairSample(
            group=int(self.meta["group"]), index=p, start=a, goal=b,
            object_ids=self.object_ids,
            start_voxels=unpack_voxels(vox[a]), goal_voxels=unpack_voxels(vox[b]),
            start_location=self["location"][a], goal_location=self["location"][b],
            constraint_voxels=unpack_voxels(self["c_voxels"]),
            constraint_location=self["c_location"],
            correspondence=np.arange(len(self.object_ids)),
            select=self["select"][p], push=self["push"][p], at_goal=self["at_goal"][p],
            cost=float(self["cost"][p]), lower_bound=float(self["lower_bound"][p]))

    def constraint_points(self, c: int) -> np.ndarray:
        off = self["c_offsets"]
        return self["c_points"][off[c]:off[c + 1]].astype(np.float32)


class Dataset:
    """All finished groups under a dataset folder; pairs indexed globally in group order."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.paths = sorted((self.root / GROUPS_DIR).glob("g*.npz"))
        self.paths = [p for p in self.paths if not p.name.endswith(".tmp.npz")]
        if not self.paths:
            raise FileNotFoundError(f"{self.root}: no dataset groups under {GROUPS_DIR}/")
        self._groups: dict[int, Group] = {}
        counts = []
        for i, path in enumerate(self.paths):
            with np.load(path) as data:
                counts.append(len(data["pair"]))
            del i
        self._starts = np.concatenate([[0], np.cumsum(counts)])

    def __len__(self) -> int:
        return int(self._starts[-1])

    def group(self, i: int) -> Group:
        if i not in self._groups:
            self._groups[i] = Group(self.paths[i])
        return self._groups[i]

    def locate(self, index: int) -> tuple[int, int]:
        """Global pair index -> (group position, pair index within the group)."""
        if not 0 <= index < len(self):
            raise IndexError(f"pair {index} out of range (dataset has {len(self)})")
        g = int(np.searchsorted(self._starts, index, side="right") - 1)
        return g, index - int(self._starts[g])

    def __getitem__(self, index: int) -> PairSample:
        g, p = self.locate(index)
        return self.group(g).pair(p)

    def __iter__(self) -> Iterator[PairSample]:
        for g in range(len(self.paths)):
            grp = self.group(g)
            for p in range(grp.n_pairs):
                yield grp.pair(p)
