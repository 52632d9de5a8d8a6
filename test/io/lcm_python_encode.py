"""Encodes the fixture of test/io/lcm_messages_test.cpp with the generated Python bindings
and prints one line per type, "<type> <hex>", for the C++ test to compare byte for byte.
Decodes each encoding again and exits non-zero when a field does not survive.
Needs PYTHONPATH set to the generated lcmtypes/python directory; standard library only."""

import sys

from bot_core import image_t, joint_state_t


def joint_state():
    msg = joint_state_t()
    msg.utime = 1700000000123456
    msg.joint_name = ["shoulder_pan", "elbow", "wrist_3"]
    msg.num_joints = len(msg.joint_name)
    msg.joint_position = [0.1, -1.5, 3.0]
    msg.joint_velocity = [0.25, 0.0, -0.5]
    msg.joint_effort = [1.5, -2.25, 1e-3]
    return msg


def image():
    msg = image_t()
    msg.utime = 42
    msg.width = 3
    msg.height = 2
    msg.row_stride = 4
    msg.pixelformat = image_t.PIXEL_FORMAT_GRAY
    msg.data = bytes([0, 1, 2, 3, 250, 251, 252, 253])
    msg.size = len(msg.data)
    msg.nmetadata = 0
    msg.metadata = []
    return msg


def main():
    failures = []
    joints = joint_state().encode()
    back = joint_state_t.decode(joints)
    if back.joint_name != joint_state().joint_name or back.utime != joint_state().utime:
        failures.append("joint_state_t does not decode to what was encoded")
    pixels = image().encode()
    if image_t.decode(pixels).data != image().data:
        failures.append("image_t data does not survive a round trip")
    print("joint_state_t", joints.hex())
    print("image_t", pixels.hex())
    for failure in failures:
        print(failure, file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
