"""Environmental constraints of the paper (Sec. V-A) as parameterised scene generators.

Each scene is a pure layout first (oriented boxes for the expert's FCL checks and support
surfaces for samplers, computable without a simulator) and then static PyBullet bodies, one per
constraint element (table, shelf, bin_0, ...) so segmentation masks name the element. The
fixed instance (evaluation) uses config/scenes.yaml defaults; random variants (training on
"arbitrary constraints") draw every dimension from its range. The parameters actually used are
kept in the instance, so a task file can rebuild exactly the same scene.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from rearrange_common import config
from sim_bridge import geometry2d as g2

SCENES = ("tabletop", "shelf", "bins", "pantry", "novel")
TRAIN_SCENES = ("tabletop", "shelf", "bins")
KINDS = ("table", "board", "riser", "wall", "divider", "bin_floor", "bin_wall")
_COLOR_OF = {"table": "table", "board": "board", "riser": "riser", "wall": "wall",
             "divider": "wall", "bin_floor": "bin", "bin_wall": "bin"}
_DIGITS = 4  # parameters are rounded so a task file rebuilds the identical layout


@dataclass(frozen=True)
class SceneBox:
    """One static oriented box: centre and half extents in metres, yaw about z in radians."""

    name: str
    kind: str
    centre: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    yaw: float = 0.0
    group: str = ""

    @property
    def top(self) -> float:
        return self.centre[2] + self.half_extents[2]

    def footprint(self, grow: float = 0.0) -> g2.Polygon:
        return g2.oriented_rect(self.centre[0], self.centre[1], self.half_extents[0] + grow,
                                self.half_extents[1] + grow, self.yaw)

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "centre": list(self.centre),
                "half_extents": list(self.half_extents), "yaw": self.yaw, "group": self.group}


@dataclass
class SupportSurface:
    """A horizontal region at height z where objects may be placed: inside ``polygon`` and
    clear of ``holes`` (convex keep-outs); both already include the margin from edges/walls."""

    name: str
    z: float
    polygon: g2.Polygon
    holes: tuple[g2.Polygon, ...] = ()

    def contains_footprint(self, poly: g2.Polygon, step: float = 0.005) -> bool:
        """Whether a convex footprint (world xy) fits entirely on the surface."""
        if not g2.contains(self.polygon, g2.densify(poly, step)).all():
            return False
        return not any(g2.convex_overlap(poly, hole) for hole in self.holes)

    def contains_point(self, xy: np.ndarray, grow: float = 0.0) -> bool:
        region = g2.inset(self.polygon, -grow) if grow else self.polygon
        return bool(g2.contains(region, np.asarray(xy)[None, :2])[0])

    def sample_xy(self, rng: np.random.Generator) -> np.ndarray:
        """A uniform point of the polygon's bounding box (callers test containment)."""
        lo, hi = self.polygon.min(axis=0), self.polygon.max(axis=0)
        return rng.uniform(lo, hi)

    def to_dict(self) -> dict:
        return {"name": self.name, "z": self.z, "polygon": self.polygon.round(5).tolist(),
                "holes": [h.round(5).tolist() for h in self.holes]}


@dataclass
class SceneLayout:
    name: str
    params: dict
    boxes: list[SceneBox]
    surfaces: list[SupportSurface]

    def surface(self, name: str) -> SupportSurface:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise KeyError(f"scene {self.name}: no surface {name!r} "
                       f"(has {[s.name for s in self.surfaces]})")

    def surface_under(self, xy: np.ndarray, bottom_z: float, tol: float = 0.01,
                      grow: float = 0.0) -> str | None:
        """The surface an object whose lowest point is at bottom_z and centre at xy rests on."""
        for s in self.surfaces:
            if abs(s.z - bottom_z) <= tol and s.contains_point(xy, grow):
                return s.name
        return None


@dataclass
class SceneInstance(SceneLayout):
    """A layout built in a PyBullet client: ``bodies`` maps each element to its body id."""

    client: int = -1
    bodies: dict[str, int] = field(default_factory=dict)

    @property
    def body_ids(self) -> list[int]:
        return list(self.bodies.values())

    def remove(self) -> None:
        for body in self.bodies.values():
            p.removeBody(body, physicsClientId=self.client)
        self.bodies.clear()


# --- helpers ------------------------------------------------------------------------------

def _box(name: str, kind: str, group: str, x: tuple[float, float], y: tuple[float, float],
         z: tuple[float, float]) -> SceneBox:
    """An axis-aligned box from its extents."""
    return SceneBox(name, kind, ((x[0] + x[1]) / 2, (y[0] + y[1]) / 2, (z[0] + z[1]) / 2),
                    ((x[1] - x[0]) / 2, (y[1] - y[0]) / 2, (z[1] - z[0]) / 2), 0.0, group)


def _platform(group: str, x: tuple[float, float], y: tuple[float, float], h: float,
              tag: str = "") -> list[SceneBox]:
    """A raised level: a white riser under a wooden board whose top is at h."""
    common = config.scenes().common
    bt, k = common.board_thickness, common.riser_inset
    return [_box(f"{group}{tag}_riser", "riser", group, (x[0] + k, x[1] - k),
                 (y[0] + k, y[1] - k), (0.0, h - bt)),
            _box(f"{group}{tag}_board", "board", group, x, y, (h - bt, h))]


def _bin(group: str, b: dict) -> tuple[list[SceneBox], tuple[str, float, g2.Polygon]]:
    """An open bin: floor and four walls, and its floor as a raw surface."""
    cfg = config.scenes()
    t, ft = cfg.common.wall_thickness, cfg.bins.floor_thickness
    cx, cy, hx, hy, h = b["cx"], b["cy"], b["inner_x"] / 2, b["inner_y"] / 2, b["wall_height"]
    xs, ys = (cx - hx - t, cx + hx + t), (cy - hy - t, cy + hy + t)
    boxes = [
        _box(f"{group}_floor", "bin_floor", group, (cx - hx, cx + hx), (cy - hy, cy + hy),
             (0.0, ft)),
        _box(f"{group}_wall_xlo", "bin_wall", group, (xs[0], cx - hx), ys, (0.0, h)),
        _box(f"{group}_wall_xhi", "bin_wall", group, (cx + hx, xs[1]), ys, (0.0, h)),
        _box(f"{group}_wall_ylo", "bin_wall", group, (cx - hx, cx + hx), (ys[0], cy - hy),
             (0.0, h)),
        _box(f"{group}_wall_yhi", "bin_wall", group, (cx - hx, cx + hx), (cy + hy, ys[1]),
             (0.0, h)),
    ]
    return boxes, (group, ft, g2.rect(cx - hx, cx + hx, cy - hy, cy + hy))


def _value(rng: np.random.Generator | None, r: config.Range) -> float:
    return round(float(r.default if rng is None else rng.uniform(r.low, r.high)), _DIGITS)


def _ranges(section: object) -> dict[str, config.Range]:
    return {k: v for k, v in vars(section).items() if isinstance(v, config.Range)}


def _check_range(scene: str, key: str, value: float, r: config.Range) -> None:
    if not r.low - 1e-9 <= value <= r.high + 1e-9:
        raise ValueError(f"scene {scene}: parameter {key}={value} is outside "
                         f"[{r.low}, {r.high}] (config/scenes.yaml)")


# --- the generators: params(rng) and layout(params) ---------------------------------------

RawSurface = tuple[str, float, g2.Polygon]


def _tabletop_params(rng: np.random.Generator | None) -> dict:
    return {}


def _tabletop(params: dict) -> tuple[list[SceneBox], list[RawSurface]]:
    return [], []


def _shelf_params(rng: np.random.Generator | None) -> dict:
    cfg = config.scenes().shelf
    side = cfg.sides[0] if rng is None else str(rng.choice(cfg.sides))
    out = {"side": side, "height": _value(rng, cfg.height), "depth": _value(rng, cfg.depth),
           "upper_rise": _value(rng, cfg.upper_rise), "upper_depth": _value(rng, cfg.upper_depth),
           "steps": 1}
    if rng is not None and rng.random() < cfg.upper_fraction:
        out["steps"] = 2
        low = max(cfg.depth.low, out["upper_depth"] + cfg.upper_min_strip)
        out["depth"] = _value(rng, config.Range(low, low, max(low, cfg.depth.high)))
    return out


def _shelf(params: dict) -> tuple[list[SceneBox], list[RawSurface]]:
    cfg, ws = config.scenes(), config.cell().workspace
    for key, r in _ranges(cfg.shelf).items():
        _check_range("shelf", key, params[key], r)
    if params["side"] not in cfg.shelf.sides:
        raise ValueError(f"scene shelf: side {params['side']!r} not in {list(cfg.shelf.sides)}")
    if params.get("steps", 1) not in (1, 2):
        raise ValueError(f"scene shelf: steps {params['steps']!r} is not 1 or 2")
    h = params["height"]

    def footprint(d: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """x and y extents of a board reaching d into the workspace from the shelf's edge."""
        ov = cfg.common.overhang
        x, y = (ws.x[0] - ov, ws.x[1] + ov), (ws.y[0] - ov, ws.y[1] + ov)
        if params["side"] == "back":  # the robot side: the step faces the camera
            x = (ws.x[0] - ov, ws.x[0] + d)
        elif params["side"] == "left":  # the robot's left, +y
            y = (ws.y[1] - d, ws.y[1] + ov)
        else:
            y = (ws.y[0] - ov, ws.y[0] + d)
        return x, y

    x, y = footprint(params["depth"])
    boxes = _platform("shelf", x, y, h)
    surfaces = [("shelf", h, g2.rect(x[0], x[1], y[0], y[1]))]
    if params.get("steps", 1) == 2:
        top = h + params["upper_rise"]
        ux, uy = footprint(params["upper_depth"])
        boxes += _platform("shelf", ux, uy, top, "_upper")
        surfaces.append(("shelf_upper", top, g2.rect(ux[0], ux[1], uy[0], uy[1])))
    return boxes, surfaces


def _bins_params(rng: np.random.Generator | None) -> dict:
    cfg, ws = config.scenes(), config.cell().workspace
    b, t = cfg.bins, cfg.common.wall_thickness
    count = b.count.default if rng is None else int(rng.integers(b.count.low, b.count.high + 1))
    slot = (ws.y[1] - ws.y[0]) / count
    out = []
    for i in range(count):
        iy = min(_value(rng, b.inner_y), round(slot - b.gap - 2 * t, _DIGITS))
        ix = _value(rng, b.inner_x)
        reach = ix / 2 + t
        cx = float(np.clip(_value(rng, b.centre_x), ws.x[0] + reach, ws.x[1] - reach))
        slack = max(0.0, (slot - b.gap - iy - 2 * t) / 2)
        jitter = 0.0 if rng is None else float(rng.uniform(-slack, slack))
        cy = ws.y[0] + slot * (i + 0.5) + jitter
        out.append({"cx": round(cx, _DIGITS), "cy": round(cy, _DIGITS), "inner_x": ix,
                    "inner_y": iy, "wall_height": _value(rng, b.wall_height)})
    return {"bins": out}


def _bins(params: dict) -> tuple[list[SceneBox], list[RawSurface]]:
    b = config.scenes().bins
    if not b.count.low <= len(params["bins"]) <= b.count.high:
        raise ValueError(f"scene bins: {len(params['bins'])} bins, expected "
                         f"{b.count.low} to {b.count.high}")
    boxes, raw = [], []
    for i, item in enumerate(params["bins"]):
        for key in ("inner_x", "inner_y", "wall_height"):
            _check_range("bins", f"bins[{i}].{key}", item[key], getattr(b, key))
        bin_boxes, surface = _bin(f"bin_{i}", item)
        boxes += bin_boxes
        raw.append(surface)
    return boxes, raw


def _section_params(section: str) -> Callable[[np.random.Generator | None], dict]:
    def make(rng: np.random.Generator | None) -> dict:
        return {k: _value(rng, r) for k, r in _ranges(getattr(config.scenes(), section)).items()}
    return make


def _pantry(q: dict) -> tuple[list[SceneBox], list[RawSurface]]:
    cfg, ws = config.scenes(), config.cell().workspace
    for key, r in _ranges(cfg.pantry).items():
        _check_range("pantry", key, q[key], r)
    t, bx, fx, sy, wy = (cfg.common.wall_thickness, q["back_x"], q["front_x"], q["split_y"],
                         q["side_wall_y"])
    top = q["high_height"]
    boxes = [*_platform("pantry", (bx, fx), (sy, wy), q["low_height"], "_low"),
             *_platform("pantry", (bx, fx), (-wy, sy), top, "_high")]
    wall_h = top + q["side_wall_height"]
    boxes += [_box("pantry_wall_left", "wall", "pantry_walls", (bx - t, ws.x[1]), (wy, wy + t),
                   (0.0, wall_h)),
              _box("pantry_wall_right", "wall", "pantry_walls", (bx - t, ws.x[1]),
                   (-wy - t, -wy), (0.0, wall_h)),
              _box("pantry_wall_back", "wall", "pantry_walls", (bx - t, bx), (-wy - t, wy + t),
                   (0.0, top + q["back_wall_height"]))]
    return boxes, [("pantry_low", q["low_height"], g2.rect(bx, fx, sy, wy)),
                   ("pantry_high", top, g2.rect(bx, fx, -wy, sy))]


def _novel(q: dict) -> tuple[list[SceneBox], list[RawSurface]]:
    cfg, ws = config.scenes(), config.cell().workspace
    for key, r in _ranges(cfg.novel).items():
        _check_range("novel", key, q[key], r)
    ov, t, h = cfg.common.overhang, cfg.common.wall_thickness, q["platform_height"]
    x0, x1 = ws.x[0] - ov, ws.x[0] + q["arm_depth"]
    x2, ya, yb, yt = x1 + q["arm_length"], q["arm_y0"], ws.y[1] - q["arm_width"], ws.y[1] + ov
    boxes = [*_platform("platform", (x0, x1), (ya, yt), h, "_a"),
             *_platform("platform", (x1, x2), (yb, yt), h, "_b")]
    l_shape = np.array([[x0, ya], [x1, ya], [x1, yb], [x2, yb], [x2, yt], [x0, yt]])
    bin_boxes, bin_surface = _bin("bin_0", {
        "cx": q["bin_centre_x"], "cy": q["bin_centre_y"], "inner_x": q["bin_size"],
        "inner_y": q["bin_size"], "wall_height": q["bin_wall_height"]})
    dx, dy = cfg.novel.divider_x, q["divider_y"]
    boxes += bin_boxes + [_box("divider", "divider", "divider", (dx.low, dx.high),
                               (dy - t / 2, dy + t / 2), (0.0, q["divider_height"]))]
    return boxes, [("platform", h, l_shape), bin_surface]


_GENERATORS: dict[str, tuple[Callable, Callable]] = {
    "tabletop": (_tabletop_params, _tabletop),
    "shelf": (_shelf_params, _shelf),
    "bins": (_bins_params, _bins),
    "pantry": (_section_params("pantry"), _pantry),
    "novel": (_section_params("novel"), _novel),
}


def scene_params(name: str, rng: np.random.Generator | None = None) -> dict:
    """The fixed instance's parameters (rng None) or a random variant's."""
    if name not in _GENERATORS:
        raise ValueError(f"scene: {name!r} is not one of {list(SCENES)}")
    return _GENERATORS[name][0](rng)


def reach_region() -> g2.Polygon:
    """Where an object centre may be: the workspace rectangle inside the Panda's reach."""
    ws, common = config.cell().workspace, config.scenes().common
    box = g2.rect(ws.x[0], ws.x[1], ws.y[0], ws.y[1])
    return g2.clip_convex(box, g2.disc(ws.max_reach, common.reach_polygon_sides))


def scene_layout(name: str, params: dict | None = None,
                 rng: np.random.Generator | None = None) -> SceneLayout:
    """The geometry of a scene: ``params`` override the defaults (or a random variant)."""
    merged = scene_params(name, rng)
    unknown = sorted(set(params or {}) - set(merged))
    if unknown:
        raise ValueError(f"scene {name}: unknown parameter {unknown[0]!r} "
                         f"(expected {sorted(merged)})")
    merged.update(params or {})
    cfg, cell = config.scenes(), config.cell()
    tb = cfg.table
    boxes, raw = _GENERATORS[name][1](merged)
    table = _box("table", "table", "table", tb.x, tb.y, (cell.workspace.table_height
                                                         - tb.thickness,
                                                         cell.workspace.table_height))
    boxes = [table, *boxes]
    raw = [("table", cell.workspace.table_height, reach_region()), *raw]
    margin, region = cfg.common.surface_margin, reach_region()
    surfaces = []
    for sname, z, poly in raw:
        shrunk = poly if sname == "table" else g2.inset(poly, margin)
        polygon = g2.clip_convex(shrunk, region)
        holes = tuple(b.footprint(margin) for b in boxes
                      if b.top > z + 1e-3 and g2.convex_overlap(b.footprint(margin), polygon))
        surfaces.append(SupportSurface(sname, round(z, _DIGITS), polygon, holes))
    return SceneLayout(name, merged, boxes, surfaces)


def build_scene(client: int, name: str, rng: np.random.Generator | None = None,
                params: dict | None = None) -> SceneInstance:
    """Create the scene's static bodies in ``client``: one body per element group."""
    layout = scene_layout(name, params, rng)
    cfg, sim = config.scenes(), config.sim()
    bodies: dict[str, int] = {}
    for group in dict.fromkeys(b.group for b in layout.boxes):
        members = [b for b in layout.boxes if b.group == group]
        origin = np.mean([b.centre for b in members], axis=0)
        frames = [list(np.asarray(b.centre) - origin) for b in members]
        quats = [list(p.getQuaternionFromEuler((0, 0, b.yaw))) for b in members]
        halves = [list(b.half_extents) for b in members]
        col = p.createCollisionShapeArray(
            [p.GEOM_BOX] * len(members), halfExtents=halves, collisionFramePositions=frames,
            collisionFrameOrientations=quats, physicsClientId=client)
        vis = p.createVisualShapeArray(
            [p.GEOM_BOX] * len(members), halfExtents=halves, visualFramePositions=frames,
            visualFrameOrientations=quats, physicsClientId=client,
            rgbaColors=[list(getattr(cfg.common.colors, _COLOR_OF[b.kind])) for b in members])
        body = p.createMultiBody(0, col, vis, list(origin), physicsClientId=client)
        p.changeDynamics(body, -1, lateralFriction=sim.friction.floor_lateral,
                         rollingFriction=sim.friction.floor_rolling, physicsClientId=client)
        bodies[group] = body
    return SceneInstance(layout.name, layout.params, layout.boxes, layout.surfaces,
                         client=client, bodies=bodies)
