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
