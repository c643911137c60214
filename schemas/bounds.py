"""Physical bounds every input number is held to (the schemas enforce them, and the solver's
URDF check applies the same ones to the numbers inside a URDF). Beyond them a number is not a
workcell any more: products overflow to inf, poses turn NaN, durations become unbounded."""

from __future__ import annotations

import math

MAX_DISTANCE = 1000.0  # m: every position, length and size (a workcell fits in 1 km)
MAX_JOINT_POSITION = 1000.0  # rad or m: joint limits and joint positions
MIN_JOINT_RANGE = 1e-3  # rad or m: upper - lower of a joint (a narrower one is a fixed joint)
MAX_DH_ANGLE = 2 * math.tau  # rad: DH alpha and theta_offset (two turns either way)
MIN_NORM = 1e-12  # a direction or quaternion shorter than this has none

MIN_JOINT_VELOCITY = 1e-3  # rad/s or m/s
MAX_JOINT_VELOCITY = 1e3
MIN_JOINT_ACCELERATION = 1e-3  # rad/s^2 or m/s^2
MAX_JOINT_ACCELERATION = 1e4
MIN_JOINT_JERK = 0.1  # rad/s^3 or m/s^3
MAX_JOINT_JERK = 1e6

MIN_LINEAR_SPEED = 1e-4  # m/s of a relative motion (0.1 mm/s)
MIN_ANGULAR_SPEED = 1e-4  # rad/s of a relative motion
MIN_SCALE = 1e-3  # timing.velocity_scale / acceleration_scale
MIN_TOLERANCE = 1e-9  # m or rad: convergence thresholds
