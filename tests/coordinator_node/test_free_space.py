"""free_spots: the spots aside that keep clear of every object and goal, within the cell."""

from dataclasses import replace

import numpy as np

from coordinator_node.free_space import BOUNDARY_STEP, free_spots, roomiest_spots
from rearrange_common import config

SETTINGS = config.CoordinatorFreeSpace(radii_m=(0.10, 0.20), directions=16, clearance_m=0.12,
                                       tries=3, typical_width_m=0.10,
                                       fallback_clearance_m=0.06)
X, Y, REACH = (0.25, 0.80), (-0.40, 0.40), 0.65


def test_the_spot_keeps_clear_and_keeps_the_height():
    me = np.array([0.5, 0.0, 0.07])
    others = [np.array([0.6, 0.0, 0.02]), np.array([0.5, 0.1, 0.02]), me]  # its own goal too
    spots = free_spots(me, others, SETTINGS, X, Y, REACH)
    assert spots
    spot = spots[0]
    assert spot[2] == me[2]
    assert min(np.linalg.norm(spot[:2] - o[:2]) for o in others) >= 0.12
    # its goal is where it stands, so the 10 cm ring is too close to it: the 20 cm ring
    assert np.isclose(np.linalg.norm(spot[:2] - me[:2]), 0.20)


def test_no_spot_outside_the_workspace_or_reach_or_in_a_crowd():
    me = np.array([0.5, 0.0, 0.02])
    ring = [me + r * np.array([np.cos(a), np.sin(a), 0.0])
            for r in (0.1, 0.2) for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)]
    assert free_spots(me, ring, SETTINGS, X, Y, REACH) == []
    corner = np.array([0.78, 0.38, 0.02])  # every spot around it is out of reach or bounds
    assert free_spots(corner, [], SETTINGS, X, Y, REACH) == []


def test_the_spots_come_nearest_ring_first_and_every_one_keeps_clear():
    me = np.array([0.5, 0.0, 0.02])
    others = [np.array([0.6, 0.0, 0.02])]
    spots = free_spots(me, others, SETTINGS, X, Y, REACH)
    assert len(spots) > 3
    radii = [np.linalg.norm(s[:2] - me[:2]) for s in spots]
    assert np.all(np.diff(radii) > -1e-9)
    assert all(np.linalg.norm(s[:2] - others[0][:2]) >= 0.12 for s in spots)


def test_a_wide_object_keeps_more_clearance():
    me = np.array([0.5, 0.0, 0.02])
    others = [np.array([0.5, 0.13, 0.02])]
    narrow = free_spots(me, others, SETTINGS, X, Y, REACH, width=0.06)
    wide = free_spots(me, others, SETTINGS, X, Y, REACH, width=0.16)
    assert len(wide) < len(narrow)
    assert all(np.linalg.norm(s[:2] - others[0][:2]) >= 0.18 - 1e-9 for s in wide)


def test_a_crowd_leaves_the_roomiest_spots_and_none_too_close():
    me = np.array([0.5, 0.0, 0.02])
    # centroids on a 14 cm grid: no ring spot is 12 cm from all, the best ones 8-10 cm
    grid = [np.array([x, y, 0.02]) for x in np.arange(0.25, 0.81, 0.14)
            for y in np.arange(-0.4, 0.41, 0.14)]
    assert free_spots(me, grid, SETTINGS, X, Y, REACH) == []
    spots = roomiest_spots(me, grid, SETTINGS, X, Y, REACH)
    assert spots
    gaps = [min(np.linalg.norm(s[:2] - g[:2]) for g in grid) for s in spots]
    assert min(gaps) >= 0.06 and np.all(np.diff(gaps) <= 1e-9)  # the most room first
    assert all(s[2] == me[2] for s in spots)
    packed = [np.array([x, y, 0.02]) for x in np.arange(0.25, 0.81, 0.05)
              for y in np.arange(-0.4, 0.41, 0.05)]
    assert roomiest_spots(me, packed, SETTINGS, X, Y, REACH) == []  # 5 cm apart: none


def _rect(cx, cy, w, h):
    return np.array([[cx - w / 2, cy - h / 2], [cx + w / 2, cy - h / 2],
                     [cx + w / 2, cy + h / 2], [cx - w / 2, cy + h / 2]])


FOOTPRINT = config.CoordinatorFreeSpace(radii_m=(0.10, 0.20), directions=16, clearance_m=0.12,
                                        tries=3, typical_width_m=0.10,
                                        fallback_clearance_m=0.06, footprint_clearance_m=0.03,
                                        footprint_fallback_m=0.01)


def test_footprint_spots_keep_the_outlines_apart():
    from coordinator_node.free_space import footprint_spots, outline_gaps

    me = np.array([0.5, 0.0, 0.03])
    box = _rect(0.5, 0.0, 0.21, 0.16)  # a flat cracker box
    others = [_rect(0.5, 0.20, 0.10, 0.10), _rect(0.65, -0.05, 0.06, 0.06), box]  # box: its goal
    spots = footprint_spots(me, box, others[:1], others[1:], FOOTPRINT, X, Y, REACH)
    assert spots and all(s[2] == me[2] for s in spots)
    gaps = outline_gaps(box, me, np.array([s[:2] for s in spots]), others).min(axis=1)
    clear = gaps >= 0.03
    assert clear[0] and np.all(np.diff(clear.astype(int)) <= 0)  # the clear ones first
    # centroid distances alone would not tell: the 10 cm ring overlaps its own goal's outline
    xy = np.array([s[:2] for s in spots])
    assert (np.linalg.norm(xy[clear] - me[:2], axis=1) > 0.15).all()


def test_a_spot_inside_a_large_outline_is_not_free():
    from coordinator_node.free_space import outline_gaps

    can = _rect(0.0, 0.0, 0.03, 0.03)
    tray_goal = _rect(0.3, 0.0, 0.30, 0.30)  # the spot at its middle is 12 cm from its edges
    gaps = outline_gaps(can, np.zeros(2), np.array([[0.3, 0.0], [0.6, 0.0]]), [tray_goal])[:, 0]
    assert gaps[0] == 0.0 and np.isclose(gaps[1], 0.15 - 0.015, atol=0.005)
    big = _rect(0.0, 0.0, 0.30, 0.30)  # and a small goal inside the mover's outline
    small_goal = _rect(0.3, 0.0, 0.02, 0.02)
    gaps = outline_gaps(big, np.zeros(2), np.array([[0.3, 0.0]]), [small_goal])[:, 0]
    assert gaps[0] == 0.0


def test_a_crowded_table_falls_back_to_the_roomiest_footprint_spots():
    from coordinator_node.free_space import footprint_spots, outline_gaps

    me = np.array([0.5, 0.0, 0.02])
    mine = _rect(0.5, 0.0, 0.06, 0.06)
    # 6 cm squares on a 16 cm grid everywhere: a 6 cm mover keeps at most 2.8 cm from them
    # (its own goal where it stands)
    crowd = [_rect(0.5 + 0.16 * i, 0.16 * j, 0.06, 0.06) for i in range(-2, 3)
             for j in range(-3, 4)]
    spots = footprint_spots(me, mine, crowd, [], FOOTPRINT, X, Y, REACH)
    gaps = outline_gaps(mine, me, np.array([s[:2] for s in spots]), crowd).min(axis=1)
    assert spots and (gaps >= 0.01).all() and (gaps < 0.03).all()
    assert np.all(np.diff(gaps) <= 1e-9)  # the most room first


def _goals_between_objects():
    """(me, my outline, objects, goals): 6 cm squares on every other point of a 16 cm grid
    and 14 cm goals everywhere between them, so that no spot is clear of all."""
    me = np.array([0.5, 0.0, 0.02])
    mine = _rect(0.5, 0.0, 0.06, 0.06)
    objects = [_rect(0.5 + 0.16 * i, 0.16 * j, 0.06, 0.06) for i in range(-2, 3)
               for j in range(-3, 4) if (i + j) % 2 == 0 and (i, j) != (0, 0)]
    goals = [_rect(0.5 + 0.16 * i + 0.08, 0.16 * j + 0.08, 0.14, 0.14) for i in range(-3, 3)
             for j in range(-3, 3)]
    return me, mine, objects, goals


def test_on_a_crowded_table_a_spot_may_cover_a_goal_but_never_an_object():
    from coordinator_node.free_space import footprint_spots, outline_gaps

    me, mine, objects, goals = _goals_between_objects()
    spots = footprint_spots(me, mine, objects, goals, FOOTPRINT, X, Y, REACH)
    xy = np.array([s[:2] for s in spots])
    assert spots and (outline_gaps(mine, me, xy, objects).min(axis=1) >= 0.01).all()
    covered = (outline_gaps(mine, me, xy, goals) <= BOUNDARY_STEP).sum(axis=1)
    assert np.all(np.diff(covered) >= 0)  # the fewest goals covered first


def _grid(x0, x1, y0, y1, z, step=0.008):
    x, y = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])


def _flat_box_beside_a_bin(with_points: bool):
    """A 21 x 16 cm flat box on the table 3 cm in front of a bin (walls 7 cm, floor 1 cm),
    its goal elsewhere (novel)."""
    from coordinator_node.episode import Scene, SceneObject

    table = _grid(0.25, 0.80, -0.45, 0.45, 0.0)
    table = table[~((table[:, 0] > 0.52) & (table[:, 0] < 0.74) & (table[:, 1] > -0.36)
                    & (table[:, 1] < -0.14))]
    walls = np.concatenate([_grid(x0, x1, y0, y1, z) for z in (0.035, 0.07) for x0, x1, y0, y1
                            in ((0.52, 0.53, -0.36, -0.14), (0.73, 0.74, -0.36, -0.14),
                                (0.52, 0.74, -0.36, -0.35), (0.52, 0.74, -0.15, -0.14))])
    floor = _grid(0.53, 0.73, -0.35, -0.15, 0.01)
    box = SceneObject("box", np.zeros(12), np.array([0.375, -0.266, 0.03]), np.zeros(10),
                      outline=_rect(0.375, -0.266, 0.21, 0.16), bottom=0.012)
    goal_box = SceneObject("box", np.zeros(12), np.array([0.40, 0.10, 0.03]), np.zeros(10),
                           outline=_rect(0.40, 0.10, 0.21, 0.16), bottom=0.012)
    points = np.concatenate([table, walls, floor]) if with_points else None
    return Scene([box], constraint_points=points), Scene([goal_box])


def test_a_spot_aside_stays_on_the_level_the_object_stands_on():
    from coordinator_node.free_space import aside_spots, footprint_spots
    from coordinator_node.support_levels import on_level, support_level

    settings = config.coordinator().free_space
    scene, goal = _flat_box_beside_a_bin(with_points=True)
    box = scene.objects[0]
    assert abs(support_level(box, scene.constraint_points, settings)) < 0.002  # the table
    spots = aside_spots(scene, goal, 0)
    assert spots
    for spot in spots:  # nothing of the bin under the box set down there
        outline = box.outline + (spot[:2] - box.z[:2])
        assert outline[:, 0].max() < 0.52 - settings.level_margin_m or \
            outline[:, 1].min() > -0.14 + settings.level_margin_m
    # without the level test, spots near the box reach into the bin
    ws, reach = config.cell().workspace, config.actors().push.max_distance_from_base
    unfiltered = footprint_spots(box.z, box.outline, [], [goal.objects[0].outline], settings,
                                 ws.x, ws.y, reach)
    assert any(not on_level(box.outline + (s[:2] - box.z[:2]), 0.0, scene.constraint_points,
                            settings) for s in unfiltered[:20])


def test_a_spot_past_a_shelf_edge_is_off_the_level():
    from coordinator_node.support_levels import on_level

    settings = config.coordinator().free_space
    points = np.concatenate([_grid(0.25, 0.45, -0.4, 0.4, 0.10), _grid(0.47, 0.80, -0.4, 0.4,
                                                                      0.0)])
    assert on_level(_rect(0.35, 0.0, 0.06, 0.06), 0.10, points, settings)
    assert not on_level(_rect(0.45, 0.0, 0.06, 0.06), 0.10, points, settings)  # over the edge


def test_the_top_outline_leaves_out_the_wall_pixels_a_mask_bled_onto():
    from coordinator_node.footprint import footprint_outline, top_outline

    top = _grid(0.30, 0.46, -0.35, -0.29, 0.33, step=0.005)  # a standing box's top face
    side = _grid(0.30, 0.46, -0.35, -0.349, 0.2, step=0.005)
    wall = _grid(0.17, 0.24, -0.43, -0.40, 0.18, step=0.01)  # 6 cm behind it
    pts = np.concatenate([top, side, wall])
    assert footprint_outline(pts)[:, 0].min() < 0.18
    assert top_outline(pts)[:, 0].min() > 0.29


def test_a_carried_object_may_be_set_aside_on_another_level_a_pushed_one_not():
    from coordinator_node.episode import Scene, SceneObject
    from coordinator_node.free_space import aside_spots

    pedestal = _grid(0.34, 0.46, -0.06, 0.06, 0.08)  # 8 cm up, no ring spot fits on it
    table = _grid(0.25, 0.80, -0.45, 0.45, 0.0)
    table = table[~((np.abs(table[:, 0] - 0.40) < 0.07) & (np.abs(table[:, 1]) < 0.07))]
    can = SceneObject("can", np.zeros(12), np.array([0.40, 0.0, 0.13]), np.zeros(10),
                      outline=_rect(0.40, 0.0, 0.066, 0.066), bottom=0.085,
                      top_outline=_rect(0.40, 0.0, 0.066, 0.066))
    goal = Scene([SceneObject("can", np.zeros(12), np.array([0.30, 0.30, 0.13]), np.zeros(10),
                              outline=_rect(0.30, 0.30, 0.066, 0.066))])
    scene = Scene([can], constraint_points=np.concatenate([pedestal, table]))
    assert aside_spots(scene, goal, 0) == []  # pushed off it, it would fall
    carried = aside_spots(scene, goal, 0, any_level=True)
    assert carried and all(abs(s[2] - 0.05) < 0.005 for s in carried)  # set down on the table
    for s in carried:  # clear of the pedestal's edge
        assert abs(s[0] - 0.40) > 0.06 + 0.033 or abs(s[1]) > 0.06 + 0.033


def test_a_carried_spot_it_can_be_pushed_back_from_comes_before_one_behind_a_wall():
    # A bowl on the table beside a bin (floor 1 cm up, within the level tolerance; walls
    # 6 cm): the nearest carried spot is in the bin, from which only another carry brings
    # it back; the farther one on the table comes first (bins: a bowl carried into a bin
    # had one grasp candidate there, out of reach, and the wall kept its push)
    from coordinator_node.episode import Scene, SceneObject
    from coordinator_node.free_space import aside_spots

    inside = (np.abs(_grid(0.25, 0.80, -0.45, 0.45, 0.0)[:, 0] - 0.64) < 0.15) & \
        (np.abs(_grid(0.25, 0.80, -0.45, 0.45, 0.0)[:, 1] - 0.22) < 0.18)
    table = _grid(0.25, 0.80, -0.45, 0.45, 0.0)[~inside]
    floor = _grid(0.50, 0.78, 0.05, 0.40, 0.01)
    wall = _grid(0.488, 0.496, 0.04, 0.41, 0.06, step=0.004)
    bowl = SceneObject("bowl", np.zeros(12), np.array([0.36, 0.22, 0.024]), np.zeros(10),
                       outline=_rect(0.36, 0.22, 0.12, 0.12), bottom=0.0,
                       top_outline=_rect(0.36, 0.22, 0.12, 0.12))
    goal = Scene([SceneObject("bowl", np.zeros(12), np.array([0.36, -0.30, 0.024]),
                              np.zeros(10), outline=_rect(0.36, -0.30, 0.12, 0.12))])
    scene = Scene([bowl], constraint_points=np.concatenate([table, floor, wall]))
    in_bin, on_table = np.array([0.62, 0.22, 0.024]), np.array([0.36, -0.05, 0.024])
    spots = aside_spots(scene, goal, 0, any_level=True, which="clear",
                        candidates=([in_bin, on_table], []))
    assert len(spots) == 2
    assert np.allclose(spots[0][:2], on_table[:2]) and np.allclose(spots[1][:2], in_bin[:2])
    assert abs(spots[1][2] - 0.034) < 0.003  # set down on the bin's floor, a level too


def test_a_crowded_table_sets_an_object_aside_on_a_corridor_last():
    from coordinator_node.free_space import footprint_spots, outline_gaps

    me = np.array([0.5, 0.0, 0.02])
    mine = _rect(0.5, 0.0, 0.06, 0.06)
    goals = [_rect(0.5 + 0.16 * i + 0.08, 0.16 * j + 0.08, 0.14, 0.14) for i in range(-3, 3)
             for j in range(-3, 3)]  # goals everywhere: only the crowded fallback is left
    corridor = _rect(0.5, -0.20, 0.60, 0.10)  # a push along x, 20 cm off
    spots = footprint_spots(me, mine, [], goals, FOOTPRINT, X, Y, REACH)
    xy = np.array([s[:2] for s in spots])
    assert (outline_gaps(mine, me, xy, [corridor]) <= BOUNDARY_STEP).any()  # some cover it
    kept = footprint_spots(me, mine, [], goals, FOOTPRINT, X, Y, REACH, [corridor])
    xy = np.array([s[:2] for s in kept])
    on = (outline_gaps(mine, me, xy, [corridor]) <= BOUNDARY_STEP)[:, 0]
    assert kept and not on[0] and on.any()  # offered, but after every spot off it
    assert np.all(np.diff(on.astype(int)) >= 0)


def test_no_spot_aside_reaches_across_a_corridors_edge():
    # A bowl set aside across a corridor's edge, its outline's first corner outside it: the
    # boundaries, compared point by point, came 2 mm apart, and the spot was taken (bins)
    from coordinator_node.free_space import footprint_spots, outline_gaps

    a = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    me = np.array([0.50, 0.10, 0.02])
    bowl = me[:2] + 0.08 * np.column_stack([np.cos(a), np.sin(a)])  # first corner at +x
    corridor = _rect(0.35, -0.10, 0.20, 0.80)  # x 0.25-0.45
    spots = footprint_spots(me, bowl, [], [], FOOTPRINT, X, Y, REACH, [corridor])
    gaps = outline_gaps(bowl, me, np.array([s[:2] for s in spots]), [corridor])[:, 0]
    spots = [s for s, g in zip(spots, gaps, strict=True) if g >= FOOTPRINT.footprint_clearance_m]
    assert spots  # the clear ones, which come first
    dense = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    for spot in spots:  # not one point of the outline, densely sampled, in the corridor
        ring = spot[:2] + 0.08 * np.cos(np.pi / 16) / np.cos(
            (dense % (np.pi / 8)) - np.pi / 16)[:, None] * np.column_stack(
            [np.cos(dense), np.sin(dense)])
        inside = (np.abs(ring[:, 0] - 0.35) < 0.10) & (np.abs(ring[:, 1] + 0.10) < 0.40)
        assert not inside.any(), spot


def test_where_the_ring_spots_are_taken_a_clear_spot_between_them_is_found():
    # Goals on every spot of the two rings (a crowded table): the grid between the rings
    # finds the free band at 20 cm instead of only spots covering goals
    from coordinator_node.free_space import footprint_spots, outline_gaps

    settings = replace(FOOTPRINT, radii_m=(0.10, 0.30))
    me = np.array([0.5, 0.0, 0.02])
    mine = _rect(0.5, 0.0, 0.02, 0.02)
    goals = [_rect(0.5 + r * np.cos(a), r * np.sin(a), 0.08, 0.08) for r in (0.10, 0.30)
             for a in np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)]
    spots = footprint_spots(me, mine, [], goals, settings, X, Y, REACH)
    xy = np.array([s[:2] for s in spots])
    clear = outline_gaps(mine, me, xy, goals).min(axis=1) >= 0.03
    assert spots and clear[0] and np.all(np.diff(clear.astype(int)) <= 0)
    far = np.linalg.norm(xy - me[:2], axis=1)
    assert (np.abs(far[clear] - 0.20) < 0.05).all()  # between the rings, never on them
    assert (far <= 0.30 + 1e-9).all()


def test_where_the_clear_spots_are_off_the_level_a_crowded_one_on_it_is_offered():
    # The only spots clear of every goal lie in the bin beside the box (off its level);
    # before, the crowded fallback came only where no spot was clear, and none was offered
    from coordinator_node.episode import Scene, SceneObject
    from coordinator_node.free_space import aside_spots
    from coordinator_node.support_levels import on_level

    settings = config.coordinator().free_space
    scene, goal = _flat_box_beside_a_bin(with_points=True)
    box = scene.objects[0]
    others = [SceneObject(f"goal_{k}", np.zeros(12), np.array([x, y, 0.03]), np.zeros(10),
                          outline=_rect(x, y, 0.10, 0.10))
              for k, (x, y) in enumerate([(x, y) for x in np.arange(0.28, 0.40, 0.11)
                                          for y in np.arange(-0.38, 0.06, 0.11)])]
    crowded = Scene([*goal.objects, *others])
    spots = aside_spots(scene, crowded, 0)
    assert spots
    for spot in spots:
        assert on_level(box.outline + (spot[:2] - box.z[:2]), 0.0, scene.constraint_points,
                        settings)


def test_without_cover_corridors_no_spot_lies_on_one():
    from coordinator_node.free_space import footprint_spots, outline_gaps

    me = np.array([0.5, 0.0, 0.02])
    mine = _rect(0.5, 0.0, 0.06, 0.06)
    goals = [_rect(0.5 + 0.16 * i + 0.08, 0.16 * j + 0.08, 0.14, 0.14) for i in range(-3, 3)
             for j in range(-3, 3)]
    corridor = _rect(0.5, -0.20, 0.60, 0.10)
    spots = footprint_spots(me, mine, [], goals, FOOTPRINT, X, Y, REACH, [corridor],
                            cover_forbidden=False)
    xy = np.array([s[:2] for s in spots])
    assert spots and (outline_gaps(mine, me, xy, [corridor]) > BOUNDARY_STEP).all()


def test_a_carried_object_may_go_past_the_farthest_ring():
    # Goals cover everything within 24 cm of the mover: within the rings (20 cm) no spot
    # clears them; carried (anywhere), the clear spots further off come first
    from coordinator_node.free_space import footprint_spots, outline_gaps

    me = np.array([0.5, 0.0, 0.02])
    mine = _rect(0.5, 0.0, 0.04, 0.04)
    goals = [_rect(0.5 + 0.1 * i, 0.1 * j, 0.08, 0.08) for i in range(-2, 3)
             for j in range(-2, 3)]
    near = footprint_spots(me, mine, [], goals, FOOTPRINT, X, Y, REACH)
    xy = np.array([s[:2] for s in near])
    assert not (outline_gaps(mine, me, xy, goals).min(axis=1) >= 0.03).any()
    far = footprint_spots(me, mine, [], goals, FOOTPRINT, X, Y, REACH, anywhere=True)
    xy = np.array([s[:2] for s in far])
    clear = outline_gaps(mine, me, xy, goals).min(axis=1) >= 0.03
    assert clear[0] and np.all(np.diff(clear.astype(int)) <= 0)
    dist = np.linalg.norm(xy[clear] - me[:2], axis=1)
    assert (dist > 0.20).all()


def test_spots_keep_a_ring_step_from_the_spots_already_refused():
    """The spots the actor refused for an object in the scene as it stands are not offered
    again, nor any spot within a ring step of them: the next step's spots are new ones. And
    no spot lies within the reach margin of the push's reach."""
    from coordinator_node.free_space import _ring_step, aside_spots

    settings = config.coordinator().free_space
    scene, goal = _flat_box_beside_a_bin(with_points=True)
    first = aside_spots(scene, goal, 0)
    again = aside_spots(scene, goal, 0, refused=first)
    assert first and again
    assert min(np.linalg.norm(a[:2] - f[:2]) for a in again for f in first) \
        >= _ring_step(settings) - 1e-9
    reach = config.actors().push.max_distance_from_base - settings.reach_margin_m
    assert all(np.hypot(*s[:2]) <= reach + 1e-9 for s in first + again)


def test_a_carried_spot_with_room_around_it_comes_before_one_inside_a_bin():
    """A can beside a bin, the table around it crowded: the nearest flat spots are on the
    bin's floor, but from there the hand could not take it again (the walls leave no room
    for the fingers): carried spots on open ground come first."""
    from coordinator_node.episode import Scene, SceneObject
    from coordinator_node.free_space import aside_spots
    from coordinator_node.support_levels import on_level

    settings = config.coordinator().free_space
    bin_scene, _ = _flat_box_beside_a_bin(with_points=True)
    points = bin_scene.constraint_points

    def obj(name, x, y, size):
        return SceneObject(name, np.zeros(12), np.array([x, y, 0.03]), np.zeros(10),
                           outline=_rect(x, y, size, size), bottom=0.0)

    can = obj("can", 0.45, -0.25, 0.05)
    crowd = [obj(f"o{k}", x, y, 0.08) for k, (x, y) in enumerate(
        [(0.45, -0.12), (0.45, -0.38), (0.33, -0.25), (0.33, -0.12), (0.33, -0.38)])]
    scene = Scene([can, *crowd], constraint_points=points)
    goal = Scene([obj("can", 0.40, 0.10, 0.05), *crowd])
    spots = aside_spots(scene, goal, 0, any_level=True)
    assert spots
    for spot in spots:  # on the table, clear of the bin's walls
        there = can.outline + (spot[:2] - can.z[:2])
        assert abs(spot[2] - can.z[2]) < 1e-6
        assert on_level(there, 0.0, points, replace(settings, level_margin_m=settings.open_room_m))


def test_where_a_ring_step_from_the_refused_spots_leaves_none_the_grid_step_is_kept():
    from coordinator_node.free_space import aside_spots

    settings = config.coordinator().free_space
    scene, goal = _flat_box_beside_a_bin(with_points=True)
    xs, ys = np.meshgrid(np.arange(0.0, 1.0, 0.04), np.arange(-0.6, 0.6, 0.04))
    refused = [np.array([x, y, 0.03]) for x, y in zip(xs.ravel(), ys.ravel(), strict=True)]
    spots = aside_spots(scene, goal, 0, refused=refused)
    assert spots  # every point lies within 2.9 cm of a refused one
    assert all(np.linalg.norm(s[:2] - r[:2]) >= settings.grid_step_m - 1e-9
               for s in spots for r in refused)


def test_spots_on_the_goal_of_an_object_that_waits_for_the_mover_come_last():
    from coordinator_node.free_space import BOUNDARY_STEP, aside_spots, outline_gaps

    scene, goal = _flat_box_beside_a_bin(with_points=True)
    box = scene.objects[0]
    first = aside_spots(scene, goal, 0)
    waiting_goal = box.outline + (first[0][:2] - box.z[:2])  # a goal right on the first spot
    spots = aside_spots(scene, goal, 0, keep_free=[waiting_goal])
    assert spots and not any(np.allclose(s, first[0]) for s in spots)
    gaps = outline_gaps(box.outline, box.z, np.array([s[:2] for s in spots]), [waiting_goal])
    assert (gaps > BOUNDARY_STEP).all()
    # where every spot lies on such a goal, they are offered all the same
    everywhere = [np.array([[0.0, -1.0], [1.0, -1.0], [1.0, 1.0], [0.0, 1.0]])]
    again = aside_spots(scene, goal, 0, keep_free=everywhere)
    assert len(again) == len(first) and all(np.allclose(a, f) for a, f in zip(again, first,
                                                                             strict=True))


def test_the_goals_kept_free_are_those_of_the_objects_waiting_for_the_mover():
    from coordinator_node.corridors import waiting_goals
    from coordinator_node.episode import Scene, SceneObject

    goals = Scene([SceneObject(f"g{k}", np.zeros(12), np.array([0.4, 0.1 * k, 0.02]),
                               np.zeros(10), outline=_rect(0.4, 0.1 * k, 0.05, 0.05))
                   for k in range(3)])
    kept = waiting_goals(goals, 1, {0: 1, 2: 0})  # goal 0 waits for 1, goal 2 for 0
    assert len(kept) == 1 and np.allclose(kept[0], goals.objects[0].outline)


def test_the_push_back_from_a_spot_is_blocked_by_a_goal_on_its_way_or_behind_it():
    from coordinator_node.episode import SceneObject
    from coordinator_node.push_paths import return_blocked

    box = SceneObject("box", np.zeros(12), np.array([0.40, -0.20, 0.03]), np.zeros(10),
                      outline=_rect(0.40, -0.20, 0.16, 0.21))
    spot, home = np.array([0.40, -0.05, 0.03]), np.array([0.40, 0.15, 0.03])
    on_the_way = _rect(0.40, 0.05, 0.06, 0.06)
    beside = _rect(0.55, 0.05, 0.06, 0.06)
    behind = _rect(0.40, -0.19, 0.06, 0.04)  # 1.5 cm behind the box at the spot: the pusher's
    assert return_blocked(box, spot, home, [on_the_way], room=0.06)
    assert not return_blocked(box, spot, home, [beside], room=0.06)
    assert return_blocked(box, spot, home, [behind], room=0.06)
    assert not return_blocked(box, spot, home, [behind], room=0.0)


def test_a_push_only_object_gets_spots_it_can_be_pushed_back_from_first():
    from coordinator_node.episode import Scene, SceneObject
    from coordinator_node.free_space import aside_spots
    from coordinator_node.push_paths import return_blocked

    scene, goal = _flat_box_beside_a_bin(with_points=True)
    box, home = scene.objects[0], goal.objects[0]
    room = config.coordinator().free_space.push_room_m
    plain = aside_spots(scene, goal, 0)
    # another object's goal just behind the first spot, as its push back to the goal sees it
    way = home.z[:2] - plain[0][:2]
    mid = plain[0][:2] - (0.105 + 0.045) * way / np.linalg.norm(way)
    other = SceneObject("can", np.zeros(12), np.array([mid[0], mid[1], 0.03]), np.zeros(10),
                        outline=_rect(mid[0], mid[1], 0.04, 0.04))
    goal = Scene([home, other])
    without = aside_spots(scene, goal, 0)
    with_home = aside_spots(scene, goal, 0, home=home)
    assert return_blocked(box, without[0], home.z, [other.outline], room)
    assert with_home and not any(return_blocked(box, s, home.z, [other.outline], room)
                                 for s in with_home)


def test_crowded_spots_cover_the_goals_of_push_only_objects_last():
    from coordinator_node.free_space import footprint_spot_sets, outline_gaps

    me, mine, objects, goals = _goals_between_objects()
    hard = [k % 2 == 0 for k in range(len(goals))]  # every other goal: a push-only object's
    _, plain = footprint_spot_sets(me, mine, objects, goals, FOOTPRINT, X, Y, REACH)
    _, ranked = footprint_spot_sets(me, mine, objects, goals, FOOTPRINT, X, Y, REACH,
                                    push_only=hard)

    def on_hard(spots):
        gaps = outline_gaps(mine, me, np.array([s[:2] for s in spots]), goals)
        return (gaps[:, hard] <= BOUNDARY_STEP).sum(axis=1)

    assert sorted(map(tuple, ranked)) == sorted(map(tuple, plain))  # the same spots
    assert np.all(np.diff(on_hard(ranked)) >= 0)  # those on the fewest push-only goals first
    assert np.any(np.diff(on_hard(plain)) < 0)  # which the plain order does not keep


def test_spots_pushed_aside_with_room_behind_the_object_for_the_pusher_come_first():
    # Spots keep clear of the other objects, so the nearest lie away from a neighbour, and
    # the pusher would stand between the two: the first three spots beside a can 2 cm
    # off a box all had the can in the pusher's way (53 of 96 spots pushed aside in three
    # trials a scene were refused so).
    from coordinator_node.episode import Scene, SceneObject
    from coordinator_node.free_space import aside_spots
    from coordinator_node.push_paths import pusher_room_blocked

    def obj(name, x, y, size):
        return SceneObject(name, np.zeros(12), np.array([x, y, 0.03]), np.zeros(10),
                           outline=_rect(x, y, size, size))

    box, can = obj("box", 0.45, 0.0, 0.08), obj("can", 0.535, 0.0, 0.05)
    goal = Scene([obj("box", 0.45, 0.30, 0.08), obj("can", 0.30, -0.30, 0.05)])
    room = config.coordinator().free_space.push_room_m
    spots = aside_spots(Scene([box, can]), goal, 0)
    assert spots and not pusher_room_blocked(box, spots[0], [can.outline], room)
    away = np.array([0.35, 0.0, 0.03])  # straight away from the can: the can behind the box
    assert pusher_room_blocked(box, away, [can.outline], room)
    assert not pusher_room_blocked(box, away, [can.outline], 0.0)


def test_a_carried_spot_may_lie_beyond_the_push_radius_a_pushed_one_not():
    # Goals tile the table within the push's radius (0.65 m): pushed, no spot is clear of
    # them; carried, the clear spots lie between that radius and the workspace's max_reach,
    # where goals may be and the pick-place brings the object back from.
    from coordinator_node.episode import Scene, SceneObject
    from coordinator_node.free_space import aside_candidates

    ws, push_radius = config.cell().workspace, config.actors().push.max_distance_from_base
    margin = config.coordinator().free_space.reach_margin_m
    me = SceneObject("mug", np.zeros(12), np.array([0.45, 0.0, 0.04]), np.zeros(10),
                     outline=_rect(0.45, 0.0, 0.06, 0.06))
    tiles = [(x, y) for x in np.arange(0.27, 0.66, 0.09) for y in np.arange(-0.40, 0.41, 0.09)
             if np.hypot(x, y) < push_radius]
    goal = Scene([SceneObject(f"g{k}", np.zeros(12), np.array([x, y, 0.04]), np.zeros(10),
                              outline=_rect(x, y, 0.08, 0.08)) for k, (x, y) in enumerate(tiles)])
    scene = Scene([me])
    pushed, _ = aside_candidates(scene, goal, 0)
    carried, _ = aside_candidates(scene, goal, 0, any_level=True)
    assert pushed == [] and carried
    radii = np.array([np.hypot(*s[:2]) for s in carried])
    assert (radii > push_radius - margin).all() and (radii <= ws.max_reach - margin).all()
