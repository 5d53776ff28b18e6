"""The coordinator's random compound training objects: they stand, fit the shape grid, are
seeded, and half of them are slim enough for the gripper."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
import pytest

from rearrange_common import config
from sim_bridge import objects as ob
from sim_bridge import scenes
from sim_bridge.compound_objects import compound_parts
from sim_bridge.tasks import make_client, settle


@pytest.fixture
def client():
    c = make_client()
    yield c
    p.disconnect(c)


def _compounds(n: int, seed: int) -> list[ob.ObjectSpec]:
    return [s for s in ob.choose_objects("train_mixed", n, np.random.default_rng(seed))
            if s.shape == "compound"]


def test_mixed_set_is_seeded_and_holds_both_kinds():
    a = ob.choose_objects("train_mixed", 60, np.random.default_rng(3))
    b = ob.choose_objects("train_mixed", 60, np.random.default_rng(3))
    assert [s.to_dict() for s in a] == [s.to_dict() for s in b]
    share = np.mean([s.shape == "compound" for s in a])
    fraction = config.objects().coordinator_compounds.fraction
    assert abs(share - fraction) < 0.2
    assert {s.shape for s in a} == {"box", "cylinder", "compound"}


def test_compounds_fit_the_grid_and_reach_both_sides_of_graspability():
    cfg = config.objects().coordinator_compounds
    specs = _compounds(300, 0)
    for spec in specs:
        assert cfg.min_parts <= len(spec.parts) <= cfg.max_parts
        pts = ob.body_points(spec)[:, :2]
        span = np.linalg.norm(pts[:, None] - pts[None], axis=-1).max()
        assert span <= cfg.max_extent + 1e-6
        assert ob.bottom_offset(spec) > 0 and ob.height(spec) > 0
    graspable = np.mean([ob.is_graspable(s) for s in specs])
    assert 0.35 < graspable < 0.85  # the slim half and a few others


def test_compounds_stand_upright_on_the_table(client):
    """Each compound, put down upright, stays so: stacked parts are centred over what they
    stand on, so none tips over."""
    scenes.build_scene(client, "tabletop")
    specs = _compounds(40, 1)[:12]
    bodies = []
    for i, spec in enumerate(specs):
        x, y = 0.30 + 0.24 * (i // 4), -0.33 + 0.22 * (i % 4)
        bodies.append(ob.spawn_object(client, spec, (x, y, ob.bottom_offset(spec) + 0.002)))
    assert settle(client, bodies)
    for body, spec in zip(bodies, specs, strict=True):
        quat = p.getBasePositionAndOrientation(body, physicsClientId=client)[1]
        assert p.getMatrixFromQuaternion(quat)[8] > np.cos(np.radians(2.0)), spec.name


def test_impossible_compound_sizes_are_refused():
    cfg = config.objects().coordinator_compounds
    tiny = dataclasses.replace(cfg, max_extent=0.03)
    with pytest.raises(RuntimeError, match="too large"):
        compound_parts(np.random.default_rng(0), tiny, 0.4)
