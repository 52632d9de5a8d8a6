#!/usr/bin/env python3
"""Runs cv2.calibrateHandEye (all five methods) on hand-eye trials: the PyPI OpenCV peer.

Usage: peer_opencv.py [TRIALS]      (reads standard input when TRIALS is omitted or '-')

Input (whitespace separated; lines starting with '#' are comments):
    <trial_id> <setup> <n>          setup 0 = eye-in-hand, 1 = eye-to-hand
    n lines of 24 numbers:          R_base_ee (9, row-major) t_base_ee (3)
                                    R_cam_ref (9, row-major) t_cam_ref (3)

Output on stdout, a header '# cv2 <version>', then per trial and method one line:
    <trial_id> <method> ok r00 r01 r02 r10 r11 r12 r20 r21 r22 tx ty tz
    <trial_id> <method> fail <message>

Conventions are those of handeye::vision::SolveWithPeer (include/handeye/vision/peer_solvers.h):
gripper2base is T_base_ee (eye-in-hand) or its inverse T_ee_base (eye-to-hand), target2cam is
T_cam_ref, and the result cam2gripper is X = T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand).
A malformed input is reported on stderr with its line number and exits with status 2.
"""

import sys

import cv2
import numpy as np

METHODS = [
    ("tsai", cv2.CALIB_HAND_EYE_TSAI),
    ("park", cv2.CALIB_HAND_EYE_PARK),
    ("horaud", cv2.CALIB_HAND_EYE_HORAUD),
    ("andreff", cv2.CALIB_HAND_EYE_ANDREFF),
    ("daniilidis", cv2.CALIB_HAND_EYE_DANIILIDIS),
]


class InputError(Exception):
    pass


def data_lines(stream):
    """Yields (line number, tokens) of the non-comment, non-empty lines."""
    for number, line in enumerate(stream, start=1):
        tokens = line.split()
        if tokens and not tokens[0].startswith("#"):
            yield number, tokens


def read_trials(stream):
    """Yields (trial_id, setup, hand poses, camera poses) with poses as 4x4 arrays."""
    lines = data_lines(stream)
    for number, tokens in lines:
        if len(tokens) != 3:
            raise InputError(f"line {number}: expected '<trial_id> <setup> <n>'")
        trial_id, setup, n = tokens[0], tokens[1], tokens[2]
        if setup not in ("0", "1") or not n.isdigit():
            raise InputError(f"line {number}: bad setup '{setup}' or count '{n}'")
        base_ee, cam_ref = [], []
        for _ in range(int(n)):
            try:
                number, tokens = next(lines)
            except StopIteration:
                raise InputError(f"trial {trial_id}: input ends before its {n} stations")
            if len(tokens) != 24:
                raise InputError(f"line {number}: expected 24 numbers, got {len(tokens)}")
            try:
                v = np.array([float(t) for t in tokens])
            except ValueError as e:
                raise InputError(f"line {number}: {e}")
            base_ee.append(pose(v[0:9], v[9:12]))
            cam_ref.append(pose(v[12:21], v[21:24]))
        yield trial_id, int(setup), base_ee, cam_ref


def pose(rotation_row_major, translation):
    T = np.eye(4)
    T[:3, :3] = rotation_row_major.reshape(3, 3)
    T[:3, 3] = translation
    return T


def inverse(T):
    R, t = T[:3, :3], T[:3, 3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ t
    return Ti


def solve(setup, base_ee, cam_ref, method):
    """Returns (R, t) of X, or raises cv2.error / ValueError."""
    hand = base_ee if setup == 0 else [inverse(T) for T in base_ee]
    R, t = cv2.calibrateHandEye(
        [T[:3, :3] for T in hand],
        [T[:3, 3].reshape(3, 1) for T in hand],
        [T[:3, :3] for T in cam_ref],
        [T[:3, 3].reshape(3, 1) for T in cam_ref],
        method=method,
    )
    R = np.asarray(R, dtype=float).reshape(3, 3)
    t = np.asarray(t, dtype=float).reshape(3)
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise ValueError("cv2 returned a non-finite result")
    return R, t


def one_line(text):
    """The message on one line, without the '> ' quoting of OpenCV's CV_Check messages."""
    return " ".join(" ".join(line.lstrip("> \t").split()) for line in str(text).splitlines()).strip()


def main(argv):
    if len(argv) > 2 or (len(argv) == 2 and argv[1] in ("-h", "--help")):
        sys.stderr.write(__doc__)
        return 2
    path = argv[1] if len(argv) == 2 else "-"
    out = sys.stdout
    out.write(f"# cv2 {cv2.__version__}\n")
    try:
        stream = sys.stdin if path == "-" else open(path)
        with stream:
            for trial_id, setup, base_ee, cam_ref in read_trials(stream):
                for name, method in METHODS:
                    try:
                        R, t = solve(setup, base_ee, cam_ref, method)
                    except cv2.error as e:
                        # e.err is the message without OpenCV's source path and signature.
                        out.write(f"{trial_id} {name} fail {one_line(getattr(e, 'err', e))}\n")
                        continue
                    except (ValueError, np.linalg.LinAlgError) as e:
                        out.write(f"{trial_id} {name} fail {one_line(e)}\n")
                        continue
                    numbers = " ".join(f"{v:.17g}" for v in list(R.reshape(9)) + list(t))
                    out.write(f"{trial_id} {name} ok {numbers}\n")
    except (InputError, OSError) as e:
        sys.stderr.write(f"peer_opencv.py: {path}: {e}\n")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
