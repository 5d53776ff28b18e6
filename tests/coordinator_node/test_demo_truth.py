"""The demo's ground-truth report names objects standing turned from their goal's upright
(coordinator_node.demo.tilt_from_goal): the paper's success reads positions only."""

from types import SimpleNamespace

import pytest
from geometry_msgs.msg import Pose
from scipy.spatial.transform import Rotation

from coordinator_node.demo import tilt_from_goal


def _pose(quat) -> Pose:
    pose = Pose()
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = quat
    return pose


def test_an_object_on_its_side_is_reported_turned_and_one_spun_about_the_vertical_is_not():
    upright = (0.0, 0.0, 0.0, 1.0)
    task = SimpleNamespace(objects=[SimpleNamespace(id="mug", goal=(0.4, 0.0, 0.04, *upright)),
                                    SimpleNamespace(id="box", goal=(0.5, 0.1, 0.03, *upright))])
    on_side = Rotation.from_euler("x", 90, degrees=True).as_quat()
    spun = Rotation.from_euler("z", 120, degrees=True).as_quat()
    truth = SimpleNamespace(object_ids=["mug", "box"], poses=[_pose(on_side), _pose(spun)])
    tilts = tilt_from_goal(task, truth)
    assert tilts["mug"] == pytest.approx(90.0, abs=0.1)
    assert tilts["box"] == pytest.approx(0.0, abs=0.1)
