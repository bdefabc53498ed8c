"""The handle finder (policies.handles) on synthetic point clouds of a drawer front, where the
handle's true place is known: a panel, a bar standing proud of it, neighbours, noise."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract.geometry import make_pose, rot_z, transform_points
from policies.handles import HandleSearch, find_handle

pytestmark = pytest.mark.unit
E = np.array([0.22, 0.25, 0.08])  # drawer half-sizes: x depth, y width, z height
PANEL_X = E[0] - 0.04  # the box includes a 4 cm handle: the panel lies 4 cm behind its front


def _grid(y: tuple[float, float], z: tuple[float, float], x: float, step: float = 0.004) -> np.ndarray:
    ys, zs = np.meshgrid(np.arange(y[0], y[1], step), np.arange(z[0], z[1], step))
    return np.stack([np.full(ys.size, x), ys.ravel(), zs.ravel()], axis=1)


def _front(handle_y: float = 0.0, handle_z: float = 0.0, handle: bool = True, neighbour: bool = False) -> np.ndarray:
    """Points in the drawer's frame: its front panel, a 16 cm bar 3.5 cm proud of it, the
    carcass's top surface behind, and optionally the drawer below with its own bar."""
    parts = [_grid((-E[1], E[1]), (-E[2], E[2]), PANEL_X), _grid((-E[1], E[1]), (-0.3, 0.3), 0.0)[:0]]
    parts.append(np.stack([np.linspace(-0.2, PANEL_X, 200), np.zeros(200), np.full(200, E[2] + 0.02)], axis=1))
    if handle:
        bar = _grid((handle_y - 0.08, handle_y + 0.08), (handle_z - 0.007, handle_z + 0.007), PANEL_X + 0.035, 0.003)
        parts.append(bar)
    if neighbour:
        parts.append(_grid((-E[1], E[1]), (-3 * E[2], -E[2] - 0.004), PANEL_X))
        parts.append(_grid((-0.08, 0.08), (-2 * E[2] - 0.007, -2 * E[2] + 0.007), PANEL_X + 0.035, 0.003))
    return np.concatenate(parts)


POSE = make_pose(rot_z(np.deg2rad(160.0)), [0.1, 0.05, 0.35])


def _world(local: np.ndarray) -> np.ndarray:
    return transform_points(POSE, local)


def test_a_centred_bar_is_found_at_its_front_middle() -> None:
    seen = find_handle(_world(_front()), POSE, E)
    assert seen is not None and seen.points > 50
    assert seen.panel_x == pytest.approx(PANEL_X, abs=0.004)
    np.testing.assert_allclose(seen.grasp, _world(np.array([[PANEL_X + 0.035, 0.0, 0.0]]))[0], atol=0.005)
    assert seen.size[0] == pytest.approx(0.16, abs=0.02)


def test_a_handle_off_centre_is_found_where_it_is_not_where_the_box_says() -> None:
    seen = find_handle(_world(_front(handle_y=0.12, handle_z=0.05)), POSE, E)
    assert seen is not None
    np.testing.assert_allclose(seen.grasp, _world(np.array([[PANEL_X + 0.035, 0.12, 0.05]]))[0], atol=0.006)


def test_an_estimate_three_centimetres_off_still_finds_the_handle() -> None:
    off = POSE @ make_pose(rot_z(np.deg2rad(4.0)), [0.02, -0.03, 0.03])  # the estimated box
    seen = find_handle(_world(_front()), off, E)
    assert seen is not None
    np.testing.assert_allclose(seen.grasp, _world(np.array([[PANEL_X + 0.035, 0.0, 0.0]]))[0], atol=0.006)


def test_the_neighbours_handle_is_not_taken() -> None:
    off = POSE @ make_pose(None, [0.0, 0.0, -0.025])  # estimate slid towards the drawer below
    seen = find_handle(_world(_front(neighbour=True)), off, E)
    assert seen is not None
    assert abs((transform_points(np.linalg.inv(POSE), seen.grasp[None])[0])[2]) < 0.01


def test_a_flush_front_or_no_points_has_no_handle() -> None:
    assert find_handle(_world(_front(handle=False)), POSE, E) is None
    assert find_handle(np.zeros((0, 3)), POSE, E) is None
    far = _world(_front()) + np.array([2.0, 0.0, 0.0])  # nothing near the estimated box
    assert find_handle(far, POSE, E) is None
    # a few stray points in front of the panel are noise, not a handle
    stray = np.concatenate([_front(handle=False), [[PANEL_X + 0.03, 0.0, 0.0]] * (HandleSearch().min_points - 1)])
    assert find_handle(_world(stray), POSE, E) is None


def test_an_upright_bar_beside_the_drawer_is_a_door_s_not_the_drawer_s() -> None:
    # a door's vertical 16 cm bar inside the estimated face, nearer its centre than the drawer's own bar
    door = _grid((0.02, 0.034), (-0.08, 0.08), PANEL_X + 0.035, 0.003)
    cloud = np.concatenate([_front(handle_y=-0.15), door])
    seen = find_handle(_world(cloud), POSE, E)
    assert seen is not None
    np.testing.assert_allclose(seen.grasp, _world(np.array([[PANEL_X + 0.035, -0.15, 0.0]]))[0], atol=0.006)
    # the door's bar alone is no handle of this drawer; a round knob (as tall as wide) is one
    assert find_handle(_world(np.concatenate([_front(handle=False), door])), POSE, E) is None
    knob = _grid((-0.015, 0.015), (-0.015, 0.015), PANEL_X + 0.03, 0.003)
    assert find_handle(_world(np.concatenate([_front(handle=False), knob])), POSE, E) is not None


def test_an_estimated_box_far_too_deep_still_finds_the_handle() -> None:
    # the estimate's depth is 15 cm too large: its front face stands 15 cm ahead of the real one
    deep = E + np.array([0.15, 0.0, 0.0])
    seen = find_handle(_world(_front()), POSE, deep)
    assert seen is not None
    np.testing.assert_allclose(seen.grasp, _world(np.array([[PANEL_X + 0.035, 0.0, 0.0]]))[0], atol=0.006)


def test_a_long_bar_seen_a_few_degrees_off_is_grasped_at_its_front_where_it_is_grasped() -> None:
    # a 60 cm bar; the estimated box is yawed 4 deg, so along the bar its front moves 2 cm
    bar = _grid((-0.3, 0.3), (-0.006, 0.006), PANEL_X + 0.02, 0.003)
    wide = E + np.array([0.0, 0.1, 0.0])
    panel = _grid((-wide[1], wide[1]), (-E[2], E[2]), PANEL_X)
    off = POSE @ make_pose(rot_z(np.deg2rad(4.0)), [0.0, 0.0, 0.0])
    seen = find_handle(_world(np.concatenate([panel, bar])), off, wide)
    assert seen is not None
    local = transform_points(np.linalg.inv(POSE), seen.grasp[None])[0]
    assert local[0] == pytest.approx(PANEL_X + 0.02, abs=0.004)  # on the bar, not 1-2 cm in front of it
    assert abs(local[1]) < 0.01


def test_a_handle_beyond_the_estimated_face_is_a_neighbours_and_never_taken() -> None:
    """A flush drawer with the drawer below it in view: the only handle in the search window is
    the neighbour's, centred 2 cm below the estimated face's lower edge; it is not this drawer's."""
    off = POSE @ make_pose(None, [0.0, 0.0, -0.06])  # estimate slid 6 cm towards the drawer below
    points = _world(_front(handle=False, neighbour=True))
    assert find_handle(points, off, E) is None
    # the same handle, 1 cm inside the estimated face, is taken: the window does hold it
    inside = POSE @ make_pose(None, [0.0, 0.0, -0.085])
    seen = find_handle(points, inside, E)
    assert seen is not None
    assert (transform_points(np.linalg.inv(POSE), seen.grasp[None])[0])[2] == pytest.approx(-2 * E[2], abs=0.01)


def _local(point: np.ndarray) -> np.ndarray:
    """A world point in the real drawer's frame."""
    return transform_points(np.linalg.inv(POSE), point[None])[0]


def test_a_flat_panel_is_found_exactly_where_it_crosses_the_estimates_axis() -> None:
    """On a flat front the panel is the plane its points lie on (to half a millimetre), not an
    average with the handle in front of it; ``panel_x`` is where that plane crosses the estimated
    box's x axis, for an estimate yawed off the real box as for one on it."""
    seen = find_handle(_world(_front()), POSE, E)
    assert seen is not None
    assert seen.panel_x == pytest.approx(PANEL_X, abs=5e-4)
    yaw = np.deg2rad(12.0)
    yawed = find_handle(_world(_front()), POSE @ make_pose(rot_z(yaw), [0.0, 0.0, 0.0]), E)
    assert yawed is not None
    assert yawed.panel_x == pytest.approx(PANEL_X / np.cos(yaw), abs=5e-4)


def test_the_same_points_give_the_same_sighting_to_the_bit() -> None:
    """The panel search is seeded: on a noisy front (each RANSAC plane holds a different share of
    the points) the same points give the same handle, twice."""
    cloud = _front()
    cloud[:, 0] += np.random.default_rng(4).normal(0.0, 0.003, len(cloud))
    a = find_handle(_world(cloud), POSE, E)
    b = find_handle(_world(cloud), POSE, E)
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.grasp, b.grasp)
    assert (a.points, a.panel_x) == (b.points, b.panel_x)
    np.testing.assert_array_equal(a.size, b.size)


def test_a_table_in_the_window_is_no_panel_however_many_points_it_holds() -> None:
    """A horizontal surface in the search window (a table top just below the drawer's bottom, seen
    densely) holds more points than the front panel, but it does not face the box's x: the panel
    is still the front, and the handle on it is found."""
    xs, ys = np.meshgrid(np.arange(E[0] - 0.1, E[0] + 0.06, 0.002), np.arange(-E[1], E[1], 0.002))
    table = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, -E[2] - 0.01)], axis=1)
    cloud = np.concatenate([_front(), table])
    seen = find_handle(_world(cloud), POSE, E)
    assert seen is not None
    assert seen.panel_x == pytest.approx(PANEL_X, abs=5e-4)
    np.testing.assert_allclose(_local(seen.grasp), [PANEL_X + 0.035, 0.0, 0.0], atol=0.005)


def test_drawers_of_any_proportions_have_their_handles_found() -> None:
    """Wide and shallow, narrow and deep, tall with its handle near the top: the search window is
    the estimated box's own front face, whatever its proportions."""
    for extents, handle_z in (([0.22, 0.45, 0.08], 0.0), ([0.35, 0.10, 0.08], 0.0), ([0.22, 0.15, 0.30], 0.22)):
        e = np.array(extents)
        panel_x = e[0] - 0.04
        face = _grid((-e[1], e[1]), (-e[2], e[2]), panel_x)
        bar = _grid((-0.06, 0.06), (handle_z - 0.007, handle_z + 0.007), panel_x + 0.035, 0.003)
        seen = find_handle(_world(np.concatenate([face, bar])), POSE, e)
        assert seen is not None, extents
        np.testing.assert_allclose(_local(seen.grasp), [panel_x + 0.035, 0.0, handle_z], atol=0.005)


def test_an_estimated_face_too_narrow_still_sees_the_whole_handle_near_its_edge() -> None:
    """The estimate's face ends 5 cm short of the real one's edge, just where the handle ends: the
    margin keeps the handle whole, so it is grasped at its middle and measured in full."""
    narrow = E - np.array([0.0, 0.05, 0.0])
    seen = find_handle(_world(_front(handle_y=0.12)), POSE, narrow)
    assert seen is not None
    np.testing.assert_allclose(_local(seen.grasp), [PANEL_X + 0.035, 0.12, 0.0], atol=0.004)
    assert seen.size[0] == pytest.approx(0.9 * 0.16, abs=0.01)  # the 5th to 95th percentile of a 16 cm bar


def test_an_open_drawer_below_is_no_panel_of_this_one() -> None:
    """The drawer below stands 5 cm open: its front, larger in view than this drawer's panel, lies
    outside this drawer's window but for a strip along its edge, and this drawer's handle is found
    on this drawer's panel."""
    below = _grid((-E[1], E[1]), (-4 * E[2], -E[2] - 0.004), PANEL_X + 0.05)
    seen = find_handle(_world(np.concatenate([_front(), below])), POSE, E)
    assert seen is not None
    assert seen.panel_x == pytest.approx(PANEL_X, abs=5e-4)
    np.testing.assert_allclose(_local(seen.grasp), [PANEL_X + 0.035, 0.0, 0.0], atol=0.005)


def test_an_object_standing_in_front_of_the_drawer_is_no_part_of_it() -> None:
    """A box stands 15 cm in front of the drawer, hiding its lower half: its face, more points than
    the panel left in view, lies beyond the window's reach ahead of the front, and the handle above
    it is found on the drawer's panel."""
    upper = _front(handle_z=0.04)
    upper = upper[(upper[:, 2] >= 0.0) | (upper[:, 0] < PANEL_X - 0.01)]
    box = _grid((-E[1] - 0.03, E[1] + 0.03), (-E[2] - 0.03, 0.0), E[0] + 0.15, 0.003)
    seen = find_handle(_world(np.concatenate([upper, box])), POSE, E)
    assert seen is not None
    np.testing.assert_allclose(_local(seen.grasp), [PANEL_X + 0.035, 0.0, 0.04], atol=0.005)


def test_a_handle_of_min_points_points_is_a_handle() -> None:
    """A cluster of ``min_points`` points in front of the panel is a (small) handle; one fewer is noise."""
    n = HandleSearch().min_points
    knob = np.concatenate([_front(handle=False), [[PANEL_X + 0.03, 0.0, 0.0]] * n])
    seen = find_handle(_world(knob), POSE, E)
    assert seen is not None and seen.points == n
    np.testing.assert_allclose(_local(seen.grasp), [PANEL_X + 0.03, 0.0, 0.0], atol=1e-9)
    assert find_handle(_world(knob[:-1]), POSE, E) is None


def test_a_sparse_bar_zigzagging_across_a_grid_row_is_one_handle() -> None:
    """A thin bar sampled about once a centimetre, its points stepping up and down across a cell
    boundary of the clustering grid, touches its neighbours' cells only at their corners: it is
    still one handle (8-connected), not sixteen stray points."""
    ys = np.arange(-0.08, 0.08, 0.01) + 0.005
    zs = np.where(np.arange(len(ys)) % 2 == 0, 0.002, -0.002)
    bar = np.stack([np.full(len(ys), PANEL_X + 0.035), ys, zs], axis=1)
    seen = find_handle(_world(np.concatenate([_front(handle=False), bar])), POSE, E)
    assert seen is not None and seen.points == len(ys)
    np.testing.assert_allclose(_local(seen.grasp), [PANEL_X + 0.035, 0.0, 0.0], atol=0.005)


def test_of_two_handles_on_the_face_the_one_nearest_its_centre_is_taken() -> None:
    """A bar up and to the right of the centre and a knob farther off to the left, at mid-height:
    the bar (7 cm from the centre, against the knob's 15 cm) is the handle; of two knobs, likewise
    the nearer."""
    knob = _grid((-0.165, -0.135), (-0.015, 0.015), PANEL_X + 0.03, 0.003)
    cloud = np.concatenate([_front(handle_y=0.05, handle_z=0.05), knob])
    seen = find_handle(_world(cloud), POSE, E)
    assert seen is not None
    np.testing.assert_allclose(_local(seen.grasp), [PANEL_X + 0.035, 0.05, 0.05], atol=0.005)
    # two knobs: one 7 cm to the right at mid-height, one 8.5 cm off down and to the right
    knobs = [
        _grid((y - 0.015, y + 0.015), (z - 0.015, z + 0.015), PANEL_X + 0.03, 0.003)
        for y, z in ((0.07, 0.0), (0.06, -0.06))
    ]
    seen = find_handle(_world(np.concatenate([_front(handle=False), *knobs])), POSE, E)
    assert seen is not None
    np.testing.assert_allclose(_local(seen.grasp)[1:], [0.07, 0.0], atol=0.005)


def test_a_handle_off_centre_is_measured_across_the_face() -> None:
    """The handle's size is its extent across the face (width, height), wherever on the face it is:
    a 16 cm x 1.4 cm bar 5 cm above the centre (5th to 95th percentiles of its points)."""
    seen = find_handle(_world(_front(handle_z=0.05)), POSE, E)
    assert seen is not None
    np.testing.assert_allclose(seen.size, [0.9 * 0.16, 0.9 * 0.014], atol=0.004)


def test_a_neighbours_handle_off_to_one_side_beyond_the_face_is_never_taken() -> None:
    """The drawer below's handle sits off to one side and centred 2 cm below the estimated face's
    lower edge: it lies beyond the face however its points lie across, and the flush drawer has none."""
    off = POSE @ make_pose(None, [0.0, 0.0, -0.06])  # estimate slid 6 cm towards the drawer below
    below = _grid((-E[1], E[1]), (-3 * E[2], -E[2] - 0.004), PANEL_X)
    bar = _grid((0.02, 0.18), (-2 * E[2] - 0.007, -2 * E[2] + 0.007), PANEL_X + 0.035, 0.003)
    points = _world(np.concatenate([_front(handle=False), below, bar]))
    assert find_handle(points, off, E) is None
    # the same handle, 1 cm inside the estimated face, is taken: the window does hold it
    seen = find_handle(points, POSE @ make_pose(None, [0.0, 0.0, -0.085]), E)
    assert seen is not None
    np.testing.assert_allclose(_local(seen.grasp)[1:], [0.1, -2 * E[2]], atol=0.01)


def test_a_side_neighbours_handle_beyond_the_face_is_never_taken() -> None:
    """The drawer beside this flush one has its handle reaching into the search window past the
    estimated face's side edge: centred beyond the face, it is not this drawer's."""
    side = _grid((E[1] + 0.004, 3 * E[1]), (-E[2], E[2]), PANEL_X)
    bar = _grid((E[1] + 0.01, E[1] + 0.17), (-0.007, 0.007), PANEL_X + 0.035, 0.003)
    assert find_handle(_world(np.concatenate([_front(handle=False), side, bar])), POSE, E) is None


def test_a_grasp_band_narrower_than_the_points_spacing_grasps_the_whole_handle() -> None:
    """With too few points within the grasp band of the handle's middle, the grasp is taken from all
    of the handle's points: a grasp point still, at the bar's front middle."""
    seen = find_handle(_world(_front()), POSE, E, HandleSearch(grasp_band=1e-5))
    assert seen is not None
    np.testing.assert_allclose(_local(seen.grasp), [PANEL_X + 0.035, 0.0, 0.0], atol=0.005)


def test_a_long_bar_off_centre_seen_a_few_degrees_off_is_grasped_at_its_front_where_it_is_grasped() -> None:
    """A 60 cm bar to one side of a wide front under an estimate yawed 4 deg: the front is taken
    near where the bar is grasped (its middle), not at the bar's most forward end."""
    bar = _grid((0.0, 0.6), (-0.006, 0.006), PANEL_X + 0.02, 0.003)
    wide = E + np.array([0.0, 0.45, 0.0])
    panel = _grid((-wide[1], wide[1]), (-E[2], E[2]), PANEL_X)
    off = POSE @ make_pose(rot_z(np.deg2rad(4.0)), [0.0, 0.0, 0.0])
    seen = find_handle(_world(np.concatenate([panel, bar])), off, wide)
    assert seen is not None
    local = _local(seen.grasp)
    assert local[0] == pytest.approx(PANEL_X + 0.02, abs=0.004)
    assert local[1] == pytest.approx(0.3, abs=0.01)


def test_on_a_door_the_handle_is_the_narrow_cluster_farthest_from_the_hinge() -> None:
    """A door's front (its frame as a drawer's): a wide window frame standing proud near the
    middle and an upright bar by the free edge (+y), the hinge along the -y edge. Without the
    hinge the finder takes the frame nearest the face's centre; with it, the bar."""
    panel = _grid((-E[1], E[1]), (-E[2], E[2]), PANEL_X)
    frame = np.concatenate(
        [
            _grid((-0.12, 0.08), (-0.06, -0.05), PANEL_X + 0.02, 0.003),
            _grid((-0.12, 0.08), (0.05, 0.06), PANEL_X + 0.02, 0.003),
            _grid((-0.12, -0.11), (-0.06, 0.06), PANEL_X + 0.02, 0.003),
            _grid((0.07, 0.08), (-0.06, 0.06), PANEL_X + 0.02, 0.003),
        ]
    )
    bar = _grid((0.205, 0.219), (-0.07, 0.07), PANEL_X + 0.035, 0.003)
    points = _world(np.concatenate([panel, frame, bar]))
    upright = HandleSearch(max_upright=1e9, max_across=0.06)
    hinge = (_world(np.array([[PANEL_X, -E[1], 0.0]]))[0], POSE[:3, :3] @ np.array([0.0, 0.0, 1.0]))
    near_centre = find_handle(points, POSE, E, upright)
    assert near_centre is not None and abs(transform_points(np.linalg.inv(POSE), near_centre.grasp[None])[0, 1]) < 0.13
    seen = find_handle(points, POSE, E, upright, hinge)
    assert seen is not None
    np.testing.assert_allclose(transform_points(np.linalg.inv(POSE), seen.grasp[None])[0, 1:], [0.212, 0.0], atol=0.01)
    # a wide cluster is no handle even at the free edge
    wide = _grid((0.1, 0.24), (-0.07, 0.07), PANEL_X + 0.035, 0.003)
    assert find_handle(_world(np.concatenate([panel, wide])), POSE, E, upright, hinge) is None
