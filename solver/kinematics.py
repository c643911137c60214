"""POST /v1/kinematics: poses, the relative Jacobians and J_R's singular values."""

from __future__ import annotations

import numpy as np

import schemas

from .convert import pose_from_se3, workcell_from_schema
from .errors import NO_DEADLINE, Deadline, InvalidInput
from .jacobians import KinematicState, relative_distance_jacobian, relative_position_jacobian
from .urdf import URDFLimits


def evaluate_kinematics(
    request: schemas.KinematicsRequest,
    deadline: Deadline = NO_DEADLINE,
    urdf_limits: URDFLimits = URDFLimits(),
) -> schemas.KinematicsResponse:
    deadline.check()
    try:
        workcell = workcell_from_schema(request.workcell, urdf_limits)
    except InvalidInput as error:
        raise error.under("workcell") from None
    q = workcell.check_positions(request.positions)
    state = KinematicState(workcell, q)
    J_R = state.relative_jacobian()
    return schemas.KinematicsResponse(
        joint_names=workcell.joint_names,
        tool_poses=[pose_from_se3(T) for T in state.tool_poses],
        relative_pose=pose_from_se3(state.relative_pose),
        jacobians=schemas.Jacobians(
            relative=J_R.tolist(),
            relative_distance=relative_distance_jacobian(state.relative_pose, J_R).tolist(),
            relative_position=relative_position_jacobian(J_R).tolist(),
        ),
        singular_values=np.linalg.svd(J_R, compute_uv=False).tolist(),
    )
