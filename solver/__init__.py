"""Tandem's mathematics: the two-arm workcell, the paper's Jacobians and their resolvers.

EQUATIONS indexes C. L. Lewis's equations to the one function that implements each (its
docstring cites "Lewis eq. N"; tests/test_equation_index.py holds the index true). Other
places may name an equation they use, never as "Lewis eq.".
"""

_U_CHAIN = "solver.jacobians.relative_jacobian_from_u_chain"
_PINV = "solver.resolve.pinv.resolve"

EQUATIONS: dict[int, str] = {
    1: _U_CHAIN,  # T_R^-1 as the product of the two chains
    2: _U_CHAIN,  # the U_i recursion
    3: _U_CHAIN,  # U_i's columns n, o, a, p
    4: _U_CHAIN,  # w_i
    5: _U_CHAIN,  # v_i
    6: _U_CHAIN,  # J_R = diag(Rot_R, Rot_R) [v; w]
    7: "solver.jacobians.relative_distance_jacobian",  # J_RD
    8: "solver.jacobians.relative_position_jacobian",  # J_RP
    9: _PINV,  # mating: J_R^+ [v_R; w_R] + qdot_H
    10: _PINV,  # approach: J_RD^+ [d_dot; w] + P_RD J_RP^+ v_R + qdot_H
    11: _PINV,  # qdot_H = P_JR J_C^+ z_H
    12: "solver.resolve.pinv.composite",  # J_C and z_H stacked from the criteria
    13: "solver.jacobians.KinematicState.point_jacobian",  # J_iO
    14: "solver.tasks.avoidance.ObstacleAvoidance.rows",  # z_iO = -n_hat / d
    15: "solver.tasks.joints.joint_limit_requests",  # J_iL rows and z_iL
    16: "solver.jacobians.KinematicState.absolute_jacobian",  # J_iA
}
