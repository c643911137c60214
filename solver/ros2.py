"""The trajectory as ROS 2 trajectory_msgs/JointTrajectory messages (API.md, "ROS 2"): one
of every joint, and one per arm for ros2_control's one joint_trajectory_controller per arm
(a controller refuses joints it does not own). Every message has the same time_from_start
grid and the same header.stamp, so both arms start together."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

import schemas

from .errors import InvalidInput

if TYPE_CHECKING:
    from .timing import Timed
    from .workcell import Workcell


def check_joint_names(timing: schemas.Timing, workcell: Workcell) -> None:
    """ros2_joint_names renames joints that exist, and leaves each per-arm message's names
    unique (both arms' controllers may well call their joints alike)."""
    for name in timing.ros2_joint_names:
        if name not in workcell.joint_names:
            raise InvalidInput(
                ("timing", "ros2_joint_names", name),
                f"unknown joint {name!r}; joints are {', '.join(workcell.joint_names)}",
            )
    renamed = controller_names(timing, workcell)
    for part in _parts(workcell):
        names = renamed[part]
        for index, name in enumerate(names):
            if name in names[:index]:
                clashing = [workcell.joint_names[part][i] for i, n in enumerate(names) if n == name]
                raise InvalidInput(
                    ("timing", "ros2_joint_names", clashing[-1]),
                    f"{' and '.join(clashing)} would both be named {name!r} in one message",
                )


def controller_names(timing: schemas.Timing, workcell: Workcell) -> list[str]:
    """Each joint's name in its per-arm message: ros2_joint_names' where given, else the
    arm's own (Tandem's name without its '<robot>/' prefix: the URDF's joint name, a DH
    arm's joint1..N, a shared joint's own)."""
    return [
        timing.ros2_joint_names.get(name, name.split("/", 1)[-1]) for name in workcell.joint_names
    ]


def _parts(workcell: Workcell) -> list[slice]:
    """The joints of each per-arm message: each arm's, then the shared ones if any."""
    shared = [workcell.shared_slice] if workcell.shared_slice.stop > 0 else []
    return [*workcell.arm_slices, *shared]


def _message(
    names: list[str],
    times: list[schemas.Ros2Duration],
    timed: Timed,
    columns: slice,
    stamp: schemas.Ros2Duration,
) -> schemas.Ros2JointTrajectory:
    positions = timed.positions[:, columns].tolist()
    velocities = timed.velocities[:, columns].tolist()
    accelerations = timed.accelerations[:, columns].tolist()
    points = [
        schemas.Ros2TrajectoryPoint.model_construct(
            positions=p, velocities=v, accelerations=a, effort=[], time_from_start=t
        )
        for p, v, a, t in zip(positions, velocities, accelerations, times)
    ]
    return schemas.Ros2JointTrajectory.model_construct(
        header=schemas.Ros2Header.model_construct(stamp=stamp, frame_id=""),
        joint_names=names,
        points=points,
    )


def ros2_messages(
    timing: schemas.Timing, workcell: Workcell, timed: Timed
) -> tuple[schemas.Ros2JointTrajectory, list[schemas.Ros2JointTrajectory]]:
    """(the message of every joint, under Tandem's names, which stay unique; the per-arm
    messages, under each arm's own names or ros2_joint_names)."""
    nanoseconds = np.rint(timed.times * 1e9).astype(np.int64).tolist()
    times = [
        schemas.Ros2Duration.model_construct(sec=ns // 10**9, nanosec=ns % 10**9)
        for ns in nanoseconds
    ]
    given = timing.ros2_stamp
    stamp = schemas.Ros2Duration.model_construct(
        sec=given.sec if given else 0, nanosec=given.nanosec if given else 0
    )
    names = controller_names(timing, workcell)
    every = _message(list(workcell.joint_names), times, timed, slice(None), stamp)
    per_arm = [_message(names[part], times, timed, part, stamp) for part in _parts(workcell)]
    return every, per_arm
