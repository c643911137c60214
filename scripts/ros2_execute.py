#!/usr/bin/env python3
"""Execute a Tandem trajectory on two ros2_control joint_trajectory_controllers, one per arm.

    python3 scripts/ros2_execute.py plan.json \\
        --controller /left_arm_controller/follow_joint_trajectory \\
        --controller /right_arm_controller/follow_joint_trajectory [--lead 1.0]

plan.json is a /v1/plan answer (or a GET /v1/jobs/{id} answer) planned with
`timing.ros2: true`, so it carries `ros2_per_arm`: one JointTrajectory per arm, in the
workcell's order (with `timing.ros2_joint_names` the controllers' joint names). The i-th
--controller gets the i-th message. Both goals carry the same header.stamp: the request's
`timing.ros2_stamp` if it gave one, else now + --lead s on this node's clock, so both arms
start together however late each goal arrives. If either controller refuses its goal, the
other is cancelled. Exit status 0 when both report SUCCESSFUL.

Needs a ROS 2 installation (rclpy, control_msgs, trajectory_msgs); the message-building part
(joint_trajectory) needs none and is tested with rosbags' message types."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class MessageTypes:
    """The classes that make a trajectory_msgs/JointTrajectory (rclpy's, or rosbags')."""

    JointTrajectory: Any
    JointTrajectoryPoint: Any
    Header: Any
    Time: Any
    Duration: Any
    floats: Callable[[list[float]], Any]  # a float64[] field's value


def per_arm_messages(answer: dict) -> list[dict]:
    """The per-arm messages of a /v1/plan answer or of a job."""
    trajectory = answer["result"] if "result" in answer else answer
    if trajectory is None:
        raise SystemExit("the job has no trajectory (yet)")
    if trajectory.get("status") != "succeeded":
        raise SystemExit(f"the plan did not succeed: {trajectory.get('reason')}")
    messages = trajectory.get("ros2_per_arm")
    if not messages:
        raise SystemExit("no ros2_per_arm in the answer: plan with timing.ros2: true")
    return messages


def joint_trajectory(message: dict, types: MessageTypes, stamp: tuple[int, int] | None = None):
    """A JSON JointTrajectory as a message of `types`; stamp (sec, nanosec) replaces its
    header.stamp."""
    sec, nanosec = stamp if stamp is not None else (
        message["header"]["stamp"]["sec"],
        message["header"]["stamp"]["nanosec"],
    )
    points = [
        types.JointTrajectoryPoint(
            positions=types.floats(point["positions"]),
            velocities=types.floats(point["velocities"]),
            accelerations=types.floats(point["accelerations"]),
            effort=types.floats(point.get("effort", [])),
            time_from_start=types.Duration(
                sec=point["time_from_start"]["sec"], nanosec=point["time_from_start"]["nanosec"]
            ),
        )
        for point in message["points"]
    ]
    return types.JointTrajectory(
        header=types.Header(
            stamp=types.Time(sec=sec, nanosec=nanosec), frame_id=message["header"]["frame_id"]
        ),
        joint_names=list(message["joint_names"]),
        points=points,
    )


def common_stamp(messages: list[dict], now_nanoseconds: int, lead: float) -> tuple[int, int]:
    """The stamp both arms start at: the one the request gave, else now + lead."""
    stamps = {(m["header"]["stamp"]["sec"], m["header"]["stamp"]["nanosec"]) for m in messages}
    if len(stamps) != 1:
        raise SystemExit(f"the messages carry different stamps: {sorted(stamps)}")
    given = stamps.pop()
    if given != (0, 0):
        return given
    start = now_nanoseconds + int(round(lead * 1e9))
    return start // 10**9, start % 10**9


def _rclpy_types() -> MessageTypes:
    import array

    from builtin_interfaces.msg import Duration, Time
    from std_msgs.msg import Header
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    return MessageTypes(
        JointTrajectory, JointTrajectoryPoint, Header, Time, Duration, lambda xs: array.array("d", xs)
    )


def _execute(messages: list[dict], controllers: list[str], lead: float, timeout: float) -> int:
    import rclpy
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionClient

    rclpy.init()
    node = rclpy.create_node("tandem_execute")
    try:
        clients = [ActionClient(node, FollowJointTrajectory, name) for name in controllers]
        for name, client in zip(controllers, clients):
            if not client.wait_for_server(timeout_sec=10.0):
                print(f"no action server {name}", file=sys.stderr)
                return 2
        stamp = common_stamp(messages, node.get_clock().now().nanoseconds, lead)
        types = _rclpy_types()
        goals = []
        for message in messages:
            goal = FollowJointTrajectory.Goal()
            goal.trajectory = joint_trajectory(message, types, stamp)
            goals.append(goal)
        sent = [client.send_goal_async(goal) for client, goal in zip(clients, goals)]
        for future in sent:
            rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
        handles = [future.result() for future in sent]
        if not all(handle is not None and handle.accepted for handle in handles):
            for handle in handles:
                if handle is not None and handle.accepted:
                    handle.cancel_goal_async()
            print("a controller refused its goal: both cancelled", file=sys.stderr)
            return 3
        print(f"both goals accepted, starting at {stamp[0]}.{stamp[1]:09d}")
        results = [handle.get_result_async() for handle in handles]
        for future in results:
            rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        codes = [future.result().result.error_code if future.done() else None for future in results]
        for name, code in zip(controllers, codes):
            print(f"{name}: error_code {code}")
        return 0 if all(code == FollowJointTrajectory.Result.SUCCESSFUL for code in codes) else 4
    finally:
        node.destroy_node()
        rclpy.shutdown()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trajectory", help="a /v1/plan or GET /v1/jobs/{id} answer (JSON)")
    parser.add_argument(
        "--controller",
        action="append",
        required=True,
        help="a FollowJointTrajectory action, once per arm, in the workcell's order",
    )
    parser.add_argument("--lead", type=float, default=1.0, help="s from now to the common start")
    parser.add_argument("--timeout", type=float, default=600.0, help="s to wait for the results")
    arguments = parser.parse_args(argv)
    with open(arguments.trajectory) as file:
        messages = per_arm_messages(json.load(file))
    if len(messages) != len(arguments.controller):
        raise SystemExit(
            f"{len(messages)} per-arm messages ({', '.join(m['joint_names'][0] for m in messages)}"
            f" ...) but {len(arguments.controller)} --controller"
        )
    return _execute(messages, arguments.controller, arguments.lead, arguments.timeout)


if __name__ == "__main__":
    sys.exit(main())
