"""The independent forward kinematics the fk_check_* scripts read returned samples with:
example-robot-data's UR5 URDF loaded by pinocchio (not the solver's workcell), and each
robot's base and tool poses from the request body."""

import sys

import numpy as np
import pinocchio as pin

sys.path.insert(0, "tests")
from conftest import example_robot_data_dir  # noqa: E402

model = pin.buildModelFromUrdf(str(example_robot_data_dir() / "ur_description/urdf/ur5_robot.urdf"))
data = model.createData()
tool0 = model.getFrameId("tool0")


def se3(p: dict) -> pin.SE3:
    """A request pose ({"position", "orientation"}, fields optional) as an SE3."""
    pos, o = p.get("position", {}), p.get("orientation", {"w": 1})
    q = pin.Quaternion(o.get("w", 0.0), o.get("x", 0.0), o.get("y", 0.0), o.get("z", 0.0))
    q.normalize()
    return pin.SE3(q.matrix(), np.array([pos.get(k, 0.0) for k in "xyz"]))


def relative_poses(body: dict, positions: np.ndarray) -> list[pin.SE3]:
    """T_R = T_tool1^-1 T_tool2 at each row of positions (two UR5s, 6 joints each)."""
    robots = body["workcell"]["robots"]
    bases = [se3(r.get("base", {})) for r in robots]
    tools = [se3(r.get("tool", {})) for r in robots]

    def tool_pose(arm: int, q: np.ndarray) -> pin.SE3:
        pin.framesForwardKinematics(model, data, q)
        return bases[arm] * data.oMf[tool0] * tools[arm]

    return [tool_pose(0, q[:6]).actInv(tool_pose(1, q[6:])) for q in positions]
