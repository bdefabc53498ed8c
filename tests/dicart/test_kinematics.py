import numpy as np
from scipy.spatial.transform import Rotation

from dicart.kinematics import couple, head_targets, signed_angle
from harness.geometry import make_pose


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
