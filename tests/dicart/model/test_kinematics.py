"""Kinematic coupling against its own inverse, and the heads' loss against closed forms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from dicart.model.kinematics import couple, direction_loss, head_targets, kin_loss, signed_angle
from harness.contract.geometry import make_pose

pytestmark = pytest.mark.unit


def test_coupling_inverts_the_head_targets_for_both_joint_types() -> None:
    rng = np.random.default_rng(0)
    for kind in ("revolute", "prismatic"):
        for _ in range(20):
            t_parent = make_pose(Rotation.random(random_state=rng.integers(1 << 30)).as_matrix(), rng.normal(size=3))
            u_p = np.array([0.0, -1.0, 0.0]) if kind == "revolute" else np.array([1.0, 0.0, 0.0])
            q_p, rest = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.1
            state = rng.uniform(-1, 2) if kind == "revolute" else rng.uniform(0, 0.3)
            u = t_parent[:3, :3] @ u_p
            q = t_parent[:3, :3] @ q_p + t_parent[:3, 3]
            t_child = couple(t_parent, kind, u, q, state, rest)
            tg = head_targets(t_parent, t_child, kind, u, q, state, centroid=np.zeros(3))
            np.testing.assert_allclose(tg["rest_offset"], rest, atol=1e-9)
            np.testing.assert_allclose(tg["axis"], u_p, atol=1e-9)  # the axis target lives in the parent frame
            u_cam = t_parent[:3, :3] @ tg["axis"]
            np.testing.assert_allclose(
                couple(t_parent, kind, u_cam, tg["pivot"], state, tg["rest_offset"]), t_child, atol=1e-9
            )
            if kind == "revolute":  # the state is recovered, sign included, from b against its rest direction
                theta = signed_angle(t_parent[:3, :3] @ tg["rest_dir"], tg["motion"], u)
                assert abs(theta - state) < 1e-9


def test_coupled_children_follow_the_closed_forms() -> None:
    """Prismatic: the parent's rotation, translated by R_p (d u_p + r). Revolute: rotated by
    theta about the axis through q, so the pivot stays put and the rotation is R(u, theta) R_p."""
    rng = np.random.default_rng(5)
    r_p = Rotation.random(random_state=6).as_matrix()
    t_parent = make_pose(r_p, [0.1, -0.2, 1.0])
    u_p, rest = np.array([1.0, 0.0, 0.0]), np.array([0.02, 0.0, 0.1])
    child = couple(t_parent, "prismatic", r_p @ u_p, rng.normal(size=3), 0.25, rest)
    np.testing.assert_allclose(child[:3, :3], r_p, atol=1e-12)
    np.testing.assert_allclose(child[:3, 3], t_parent[:3, 3] + r_p @ (0.25 * u_p + rest), atol=1e-12)
    u = r_p @ np.array([0.0, -1.0, 0.0])
    q = t_parent[:3, 3] + r_p @ np.array([-0.1, 0.0, 0.05])
    theta = 1.1
    child = couple(t_parent, "revolute", u, q, theta, np.zeros(3))
    turn = Rotation.from_rotvec(u * theta).as_matrix()
    np.testing.assert_allclose(child[:3, :3], turn @ r_p, atol=1e-12)
    np.testing.assert_allclose(child[:3, 3], q + turn @ (t_parent[:3, 3] - q), atol=1e-12)


def test_direction_loss_leads_away_from_the_antipode_of_an_axis_aligned_target() -> None:
    target = torch.tensor([[1.0, 0.0, 0.0]])
    raw = torch.tensor([[-1.0, 0.05, 0.0]], requires_grad=True)
    opt = torch.optim.Adam([raw], lr=0.02)
    for _ in range(300):
        loss = direction_loss(torch.nn.functional.normalize(raw, dim=-1), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.02  # an L1 distance stays at the antipode (a local minimum on the sphere)


def test_direction_loss_is_twice_the_sine_of_half_the_angle() -> None:
    angles = torch.tensor([0.0, 0.3, 1.0, 3.0], dtype=torch.float64)
    a = torch.stack([torch.cos(angles), torch.sin(angles), torch.zeros(4, dtype=torch.float64)], dim=-1)
    b = torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64).expand(4, -1)
    for k in range(4):
        assert float(direction_loss(a[k : k + 1], b[k : k + 1])) == pytest.approx(2 * np.sin(angles[k].item() / 2))


def _heads(rng: np.random.Generator, b: int, j: int, p: int) -> dict[str, torch.Tensor]:
    keys = {
        "axis": (b, j, 3),
        "pivot": (b, j, 3),
        "motion": (b, j, 3),
        "rest_dir": (b, j, 3),
        "rest_offset": (b, j, 3),
        "extents": (b, p, 3),
        "slide": (b, j),
    }
    return {k: torch.tensor(rng.normal(size=s), dtype=torch.float32) for k, s in keys.items()}


def test_kinematic_loss_terms_by_joint_type() -> None:
    """Prismatic: axis direction + L1 of pivot, rest offset, extents and slide; revolute: the
    motion and rest directions instead of the slide."""
    rng = np.random.default_rng(3)
    pred, batch = _heads(rng, 5, 3, 4), _heads(rng, 5, 3, 4)
    batch["rot"] = torch.eye(3, dtype=torch.float64).expand(5, 4, 3, 3)

    def l1(k: str) -> float:
        return float((pred[k] - batch[k]).abs().mean())

    def dist(k: str) -> float:
        return float((pred[k] - batch[k]).norm(dim=-1).mean())

    common = dist("axis") + l1("pivot") + l1("rest_offset") + l1("extents")
    assert float(kin_loss(pred, batch, "prismatic")) == pytest.approx(common + l1("slide"), rel=1e-5)
    assert float(kin_loss(pred, batch, "revolute")) == pytest.approx(
        common + dist("motion") + dist("rest_dir"), rel=1e-5
    )


def test_auxiliary_rotation_loss_is_the_distance_of_the_parents_first_two_columns() -> None:
    rng = np.random.default_rng(3)
    b, j, p = 5, 3, 4
    rot = torch.tensor(Rotation.random(b * p, random_state=4).as_matrix().reshape(b, p, 3, 3))
    keys = {"axis": (b, j, 3), "pivot": (b, j, 3), "rest_offset": (b, j, 3), "extents": (b, p, 3), "slide": (b, j)}
    pred = {k: torch.tensor(rng.normal(size=s), dtype=torch.float32) for k, s in keys.items()}
    batch = {k: torch.tensor(rng.normal(size=s), dtype=torch.float32) for k, s in keys.items()} | {"rot": rot}
    base = kin_loss(pred, batch, "prismatic", 0.5)
    pred["rot6"] = torch.tensor(rng.normal(size=(b, 6)), dtype=torch.float32)
    cols = np.concatenate([rot[:, 0, :, 0].numpy(), rot[:, 0, :, 1].numpy()], axis=1)
    expected = 0.5 * np.linalg.norm(pred["rot6"].numpy() - cols, axis=1).mean()
    assert float(kin_loss(pred, batch, "prismatic", 0.5) - base) == pytest.approx(expected, rel=1e-5)


def _joint(rng: np.random.Generator, kind: str, state: float) -> tuple[np.ndarray, ...]:
    """A random parent pose, a joint with its axis through q (camera frame) and the child coupled
    to it at ``state``."""
    t_parent = make_pose(Rotation.random(random_state=rng.integers(1 << 30)).as_matrix(), rng.normal(size=3))
    u_p = np.array([0.0, -1.0, 0.0]) if kind == "revolute" else np.array([1.0, 0.0, 0.0])
    u = t_parent[:3, :3] @ u_p
    q = t_parent[:3, :3] @ (rng.normal(size=3) * 0.1) + t_parent[:3, 3]
    rest = rng.normal(size=3) * 0.1
    return t_parent, u, q, rest, couple(t_parent, kind, u, q, state, rest)


@pytest.mark.parametrize("kind", ["revolute", "prismatic"])
def test_the_pivot_is_the_axis_point_nearest_the_centroid_relative_to_it(kind: str) -> None:
    rng = np.random.default_rng(20)
    for _ in range(10):
        t_parent, u, q, _, t_child = _joint(rng, kind, 0.3)
        centroid = rng.normal(size=3)
        pivot = head_targets(t_parent, t_child, kind, u, q, 0.3, centroid)["pivot"]
        assert abs(pivot @ u) < 1e-12  # the foot of the perpendicular from the centroid ...
        np.testing.assert_allclose(np.cross(centroid + pivot - q, u), 0.0, atol=1e-12)  # ... on the axis


def test_the_revolute_motion_axis_is_the_unit_direction_from_the_axis_to_the_child() -> None:
    """b is perpendicular to u, of unit length (the child sits well within a metre of the axis),
    points at the child's box centre, and its rest direction is b at state 0 whatever the state."""
    rng = np.random.default_rng(21)
    for state in (-0.7, 0.4, 1.5):
        t_parent, u, q, rest, t_child = _joint(rng, "revolute", state)
        tg = head_targets(t_parent, t_child, "revolute", u, q, state, np.zeros(3))
        b = tg["motion"]
        assert np.linalg.norm(b) == pytest.approx(1.0, abs=1e-12) and abs(b @ u) < 1e-12
        arm = t_child[:3, 3] - q
        radial = arm - (arm @ u) * u
        assert 0 < np.linalg.norm(radial) < 0.9
        np.testing.assert_allclose(radial, np.linalg.norm(radial) * b, atol=1e-12)
        closed = couple(t_parent, "revolute", u, q, 0.0, rest)
        at_rest = head_targets(t_parent, closed, "revolute", u, q, 0.0, np.zeros(3))
        np.testing.assert_allclose(tg["rest_dir"], t_parent[:3, :3].T @ at_rest["motion"], atol=1e-12)
        assert float(tg["slide"]) == 0.0 and tg["slide"].shape == ()


def test_the_prismatic_motion_axis_is_the_joint_axis_and_the_slide_its_state() -> None:
    rng = np.random.default_rng(22)
    for state in (0.0, 0.12, 0.3):
        t_parent, u, q, _, t_child = _joint(rng, "prismatic", state)
        tg = head_targets(t_parent, t_child, "prismatic", u, q, state, rng.normal(size=3))
        np.testing.assert_allclose(tg["motion"], u, atol=1e-15)
        np.testing.assert_allclose(tg["rest_dir"], t_parent[:3, :3].T @ u, atol=1e-12)  # u in the parent frame
        assert float(tg["slide"]) == state and tg["slide"].shape == ()


def test_the_auxiliary_rotation_loss_is_off_by_default_and_keeps_the_predictions_dtype() -> None:
    rng = np.random.default_rng(23)
    b, j, p = 4, 1, 2
    keys = {"axis": (b, j, 3), "pivot": (b, j, 3), "rest_offset": (b, j, 3), "extents": (b, p, 3), "slide": (b, j)}
    pred = {k: torch.tensor(rng.normal(size=s), dtype=torch.float32) for k, s in keys.items()}
    batch = {k: torch.tensor(rng.normal(size=s), dtype=torch.float32) for k, s in keys.items()}
    batch["rot"] = torch.tensor(Rotation.random(b * p, random_state=5).as_matrix().reshape(b, p, 3, 3))  # float64
    base = kin_loss(pred, batch, "prismatic")
    pred["rot6"] = torch.tensor(rng.normal(size=(b, 6)), dtype=torch.float32)
    assert float(kin_loss(pred, batch, "prismatic")) == float(base)  # rot_weight = 0 unless asked for
    assert kin_loss(pred, batch, "prismatic", 0.5).dtype == torch.float32


def test_the_kinematic_loss_leaves_missing_parts_out_of_every_mean() -> None:
    """With ``present`` (a slots network), each term is the mean over the joints and parts that
    exist: a missing child's joint heads and extents do not count, whatever they predict."""
    rng = np.random.default_rng(24)
    b, p = 4, 3
    j = p - 1
    pred, batch = _heads(rng, b, j, p), _heads(rng, b, j, p)
    for k in ("axis", "motion", "rest_dir"):
        pred[k], batch[k] = (torch.nn.functional.normalize(x[k], dim=-1) for x in (pred, batch))
    batch["rot"] = torch.eye(3, dtype=torch.float64).expand(b, p, 3, 3)
    present = torch.tensor([[1, 1, 1], [1, 1, 0], [1, 0, 0], [1, 0, 1]], dtype=torch.float32)
    for i, k in itertools.product(range(b), range(1, p)):  # a missing part's heads are far off
        if not present[i, k]:
            for key in ("axis", "pivot", "motion", "rest_dir", "rest_offset"):
                pred[key][i, k - 1] = -10.0 * batch[key][i, k - 1] + 5.0
            pred["slide"][i, k - 1] = 40.0
            pred["extents"][i, k] = 30.0
    joints = [(i, k) for i in range(b) for k in range(j) if present[i, k + 1]]
    parts = [(i, k) for i in range(b) for k in range(p) if present[i, k]]

    def dist(key: str) -> float:
        return float(np.mean([np.linalg.norm((pred[key][i, k] - batch[key][i, k]).numpy()) for i, k in joints]))

    def l1(key: str, where: list[tuple[int, int]]) -> float:
        return float(np.mean([np.abs((pred[key][i, k] - batch[key][i, k]).numpy()).mean() for i, k in where]))

    common = dist("axis") + l1("pivot", joints) + l1("rest_offset", joints) + l1("extents", parts)
    assert float(kin_loss(pred, batch, "prismatic", present=present)) == pytest.approx(
        common + l1("slide", joints), rel=1e-5
    )
    assert float(kin_loss(pred, batch, "revolute", present=present)) == pytest.approx(
        common + dist("motion") + dist("rest_dir"), rel=1e-5
    )
    everything = torch.ones(b, p)
    for kind in ("prismatic", "revolute"):  # every part present: the unmasked loss
        assert float(kin_loss(pred, batch, kind, present=everything)) == pytest.approx(
            float(kin_loss(pred, batch, kind)), rel=1e-6
        )


def test_a_masked_direction_loss_is_the_mean_over_the_counted_vectors_only() -> None:
    """One counted vector gives its own distance, two the mean of theirs, none gives 0 (not nan)."""
    a = torch.nn.functional.normalize(torch.tensor([[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.3, -1.0, 0.4]]), dim=-1)
    b = torch.tensor([[1.0, 0.0, 0.0]]).expand(3, -1)
    d = (a - b).norm(dim=-1)
    assert float(direction_loss(a, b, torch.tensor([0.0, 1.0, 0.0]))) == pytest.approx(float(d[1]), rel=1e-6)
    assert float(direction_loss(a, b, torch.tensor([1.0, 0.0, 1.0]))) == pytest.approx(float(d[0] + d[2]) / 2, rel=1e-6)
    assert float(direction_loss(a, b, torch.zeros(3))) == 0.0
