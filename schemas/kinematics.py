"""POST /v1/kinematics request and response."""

from __future__ import annotations

from pydantic import BaseModel, Field

from .geometry import PoseOutput, Strict
from .robot import JointPosition, Workcell


class KinematicsRequest(Strict):
    workcell: Workcell = Field(description="The two arms (or one two-tip model) and obstacles.")
    positions: list[JointPosition] | None = Field(
        default=None,
        max_length=128,
        description="N joint positions, robot 1's joints first. Default: the home configuration "
        "(each joint at 0, "
        "or at the middle of its range where 0 is outside it).",
    )


class Jacobians(BaseModel):
    relative: list[list[float]] = Field(description="J_R (6xN), rows [v; w] in tool 1's frame.")
    relative_distance: list[list[float]] = Field(description="J_RD (4xN), eq. 7.")
    relative_position: list[list[float]] = Field(description="J_RP (3xN), eq. 8.")


class KinematicsResponse(BaseModel):
    joint_names: list[str] = Field(
        description="Joints of the combined system in `positions` order and the Jacobians' "
        "column order, as '<robot name>/<joint name>' (a shared model's shared joints: "
        "'shared/<joint name>')."
    )
    tool_poses: list[PoseOutput] = Field(description="World poses of tool 1 and tool 2.")
    relative_pose: PoseOutput = Field(description="T_R = T_tool1^-1 T_tool2.")
    jacobians: Jacobians = Field(description="The relative Jacobians at `positions`.")
    singular_values: list[float] = Field(description="Singular values of J_R, descending.")
