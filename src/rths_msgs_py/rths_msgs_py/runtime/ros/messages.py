"""Conversions between the core's samples and status payloads and their ROS messages.

The topic names, message layout and stamp convention are defined in
:mod:`rths_msgs_py.contract`; this module adds what needs the message packages.
"""

from __future__ import annotations

from typing import Any

from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rths_msgs_py.contract import (
    INTERFACE_JOINT,
    FloorsSample,
    LoopSample,
    RecordsSample,
    decode_status,
    encode_status,
    floor_joint_names,
    floors_sample_of,
    loop_sample_of,
    split_stamp,
    step_to_stamp_ns,
)


def to_joint_state(sample: LoopSample, rate_hz: float) -> JointState:
    """Build the loop message for ``sample`` (``nan`` velocity/effort are left out)."""
    msg = JointState()
    sec, nanosec = split_stamp(step_to_stamp_ns(sample.step, rate_hz))
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.name = [INTERFACE_JOINT]
    msg.position = [sample.position]
    if sample.velocity == sample.velocity:
        msg.velocity = [sample.velocity]
    if sample.effort == sample.effort:
        msg.effort = [sample.effort]
    return msg


def from_joint_state(msg: Any, rate_hz: float) -> LoopSample:
    """Read a loop message (a ``JointState`` from rclpy or from a bag reader).

    Raises:
        ContractError: Not one interface joint, no position, or a stamp off the loop grid.

    """
    stamp = msg.header.stamp
    return loop_sample_of(
        names=list(msg.name),
        sec=stamp.sec,
        nanosec=stamp.nanosec,
        position=msg.position,
        velocity=msg.velocity,
        effort=msg.effort,
        rate_hz=rate_hz,
    )


def to_floors_state(sample: FloorsSample, rate_hz: float) -> JointState:
    """Build the ``/rths/floors`` message of ``sample``."""
    msg = JointState()
    sec, nanosec = split_stamp(step_to_stamp_ns(sample.step, rate_hz))
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.name = floor_joint_names(len(sample.numerical))
    msg.position = [*sample.numerical, *sample.reference]
    return msg


def from_floors_state(msg: Any, rate_hz: float) -> FloorsSample:
    """Read a ``/rths/floors`` message (from rclpy or a bag reader).

    Raises:
        ContractError: Not the floors' joints, or a stamp off the loop grid.

    """
    stamp = msg.header.stamp
    return floors_sample_of(
        names=list(msg.name),
        sec=stamp.sec,
        nanosec=stamp.nanosec,
        position=msg.position,
        rate_hz=rate_hz,
    )


def to_records_state(sample: RecordsSample, rate_hz: float) -> JointState:
    """Build the ``/rths/substructure/records`` message of ``sample``."""
    msg = JointState()
    sec, nanosec = split_stamp(step_to_stamp_ns(sample.step, rate_hz))
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.name = list(sample.values)
    msg.position = list(sample.values.values())
    return msg


def to_status(payload: dict[str, Any]) -> String:
    """Build a status message (``std_msgs/String`` with a JSON object)."""
    return String(data=encode_status(payload))


def from_status(msg: Any) -> dict[str, Any]:
    """Read a status message."""
    return decode_status(msg.data)
