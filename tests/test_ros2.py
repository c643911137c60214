"""ROS 2 per-arm execution (API.md, "ROS 2"): one JointTrajectory per arm, renamed joints and
a common stamp, each message built by scripts/ros2_execute.py's message-building part from
rosbags' trajectory_msgs definitions, serialised to CDR and read back."""

from __future__ import annotations

import importlib.util
import math
import sys

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

import schemas
from planning import example, run
from solver.convert import workcell_from_schema
from solver.errors import InvalidInput
from solver.ros2 import check_joint_names, ros2_messages
from solver.timing import Timed
from urdf_samples import torso_two_ur5_urdf
from live import ROOT

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"


def _script():
    spec = importlib.util.spec_from_file_location("ros2_execute", ROOT / "scripts" / "ros2_execute.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["ros2_execute"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


ROS2_EXECUTE = _script()
ROSBAGS_TYPES = ROS2_EXECUTE.MessageTypes(
    *(TYPESTORE.types[name] for name in (
        JOINT_TRAJECTORY, "trajectory_msgs/msg/JointTrajectoryPoint", "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")),
    floats=lambda values: np.asarray(values, dtype=np.float64),
)
RENAMED = {f"{arm}/{joint}": joint for arm in ("left", "right") for joint in (
    "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")}


def _planned_square() -> schemas.Trajectory:
    body = example("square_two_ur5")
    body["timing"] = {"ros2": True, "ros2_joint_names": RENAMED,
                      "ros2_stamp": {"sec": 1_800_000_000, "nanosec": 250_000_000}}
    trajectory = run(body)
    assert trajectory.status == "succeeded", trajectory.reason
    return trajectory


@pytest.fixture(scope="module")
def square() -> schemas.Trajectory:
    return _planned_square()


def test_one_message_per_arm_with_renamed_joints_and_one_stamp(square):
    every, per_arm = square.ros2_joint_trajectory, square.ros2_per_arm
    assert len(per_arm) == 2
    positions = np.array([p.positions for p in square.points])
    velocities = np.array([p.velocities for p in square.points])
    for arm, message in enumerate(per_arm):
        assert message.joint_names == [RENAMED[name] for name in square.joint_names[6 * arm: 6 * arm + 6]]
        assert (message.header.stamp.sec, message.header.stamp.nanosec) == (1_800_000_000, 250_000_000)
        own = slice(6 * arm, 6 * arm + 6)
        assert np.array_equal([p.positions for p in message.points], positions[:, own])
        assert np.array_equal([p.velocities for p in message.points], velocities[:, own])
        for ros, point in zip(message.points, square.points):  # the same grid as the samples
            assert ros.time_from_start.sec * 10**9 + ros.time_from_start.nanosec == round(point.time_from_start * 1e9)
    assert [p.time_from_start for p in per_arm[0].points] == [p.time_from_start for p in per_arm[1].points]
    # the message of all joints keeps Tandem's names (both arms' controllers name theirs alike)
    assert every.joint_names == square.joint_names
    assert [p.positions for p in every.points] == [p.positions for p in square.points]


def test_each_per_arm_message_round_trips_through_cdr(square):
    for message in square.ros2_per_arm:
        as_json = message.model_dump(mode="json")
        built = ROS2_EXECUTE.joint_trajectory(as_json, ROSBAGS_TYPES)
        raw = TYPESTORE.serialize_cdr(built, JOINT_TRAJECTORY)
        back = TYPESTORE.deserialize_cdr(bytes(raw), JOINT_TRAJECTORY)
        assert back.joint_names == as_json["joint_names"]
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1_800_000_000, 250_000_000)
        assert len(back.points) == len(as_json["points"]) > 10
        for read, sent in zip(back.points, as_json["points"]):
            for field in ("positions", "velocities", "accelerations"):
                assert read.__getattribute__(field).tolist() == sent[field]  # float64: bit for bit
            assert (read.time_from_start.sec, read.time_from_start.nanosec) == (
                sent["time_from_start"]["sec"], sent["time_from_start"]["nanosec"])
        print(f"\n[figure] {as_json['joint_names'][0]}..: {len(as_json['points'])} points, "
              f"{len(raw) / 1e3:.1f} kB of CDR")


def test_the_script_gives_both_arms_one_stamp_and_reads_plans_and_jobs(square):
    answer = square.model_dump(mode="json")
    for message in answer["ros2_per_arm"]:
        message["header"]["stamp"] = {"sec": 0, "nanosec": 0}
    messages = ROS2_EXECUTE.per_arm_messages({"id": "x", "status": "succeeded", "result": answer})
    stamp = ROS2_EXECUTE.common_stamp(messages, now_nanoseconds=5 * 10**9 + 900_000_000, lead=0.25)
    assert stamp == (6, 150_000_000)
    goals = [ROS2_EXECUTE.joint_trajectory(m, ROSBAGS_TYPES, stamp) for m in messages]
    assert {(g.header.stamp.sec, g.header.stamp.nanosec) for g in goals} == {(6, 150_000_000)}
    given = _planned_square().model_dump(mode="json")["ros2_per_arm"]
    assert ROS2_EXECUTE.common_stamp(given, 0, 1.0) == (1_800_000_000, 250_000_000)
    with pytest.raises(SystemExit, match="timing.ros2"):
        ROS2_EXECUTE.per_arm_messages({**answer, "ros2_per_arm": None})


def test_shared_joints_come_as_a_third_message():
    tools = [robot["tool"] for robot in example("screw_nut_bolt")["workcell"]["robots"]]
    workcell_json = {"model": {
        "description": {"urdf": {"xml": torso_two_ur5_urdf(), "base_link": "base_link"}},
        "arms": [{"name": "left", "tip_link": "left_tool0", "tool": tools[0]},
                 {"name": "right", "tip_link": "right_tool0", "tool": tools[1]}]}}
    workcell = workcell_from_schema(schemas.Workcell.model_validate(workcell_json))
    samples = np.random.default_rng(3).normal(size=(3, 5, workcell.dof))
    times = np.array([0.0, 0.01, 0.02, 1.5, 2.000000001])
    timed = Timed(times, *samples, tau=times, segment_bounds=[(0, 4)])
    every, per_arm = ros2_messages(schemas.Timing(ros2=True), workcell, timed)
    # Each message under the URDF's own joint names (the model's, which are unique).
    assert [m.joint_names[0] for m in per_arm] == ["left_shoulder_pan_joint", "right_shoulder_pan_joint", "waist"]
    assert [len(m.joint_names) for m in per_arm] == [6, 6, 1]
    assert [p.positions for p in per_arm[2].points] == samples[0][:, :1].tolist()
    assert [p.positions for p in per_arm[0].points] == samples[0][:, 1:7].tolist()
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in per_arm[1].points] == [
        (0, 0), (0, 10_000_000), (0, 20_000_000), (1, 500_000_000), (2, 1)]
    assert every.joint_names == workcell.joint_names


@pytest.mark.parametrize("names, field, message", [
    ({"left/nope": "x"}, "left/nope", "unknown joint"),
    ({"left/elbow_joint": "j", "left/wrist_1_joint": "j"}, "left/wrist_1_joint", "both be named"),
    ({"right/elbow_joint": "x", "right/wrist_3_joint": "x"}, "right/wrist_3_joint", "both be named"),
])
def test_renames_that_would_make_bad_messages_are_refused(names, field, message):
    workcell = workcell_from_schema(schemas.Workcell.model_validate(example("square_two_ur5")["workcell"]))
    with pytest.raises(InvalidInput, match=message) as refused:
        check_joint_names(schemas.Timing(ros2=True, ros2_joint_names=names), workcell)
    assert refused.value.loc == ("timing", "ros2_joint_names", field)


def test_stamps_are_builtin_interfaces_time():
    for stamp in ({"sec": -1, "nanosec": 0}, {"sec": 0, "nanosec": 10**9}, {"sec": 2**31, "nanosec": 0}):
        with pytest.raises(ValueError):
            schemas.Timing(ros2_stamp=stamp)
    assert schemas.Timing(ros2_stamp={"sec": 2**31 - 1, "nanosec": 999_999_999}).ros2_stamp.sec == 2**31 - 1
    assert math.isfinite(schemas.Timing().sample_period)


def test_per_arm_messages_carry_each_urdfs_joint_names_by_default():
    """Without ros2_joint_names each arm's message names its joints as the arm's URDF does
    (the catalog Panda's panda_joint1..7, for both arms), and still round-trips through CDR;
    the message of all joints keeps Tandem's prefixed, unique names."""
    body = example("approach_screw_two_panda")
    body["timing"] = {"ros2": True}
    trajectory = run(body)
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    urdf_names = [[joint.name for joint in arm.chain.joints] for arm in workcell.arms]
    assert urdf_names[0] == [f"panda_joint{k}" for k in range(1, 8)] == urdf_names[1]
    assert [m.joint_names for m in trajectory.ros2_per_arm] == urdf_names
    assert trajectory.ros2_joint_trajectory.joint_names == trajectory.joint_names
    for message in trajectory.ros2_per_arm:
        as_json = message.model_dump(mode="json")
        built = ROS2_EXECUTE.joint_trajectory(as_json, ROSBAGS_TYPES)
        back = TYPESTORE.deserialize_cdr(bytes(TYPESTORE.serialize_cdr(built, JOINT_TRAJECTORY)), JOINT_TRAJECTORY)
        assert back.joint_names == as_json["joint_names"] and len(back.points) == len(as_json["points"])
