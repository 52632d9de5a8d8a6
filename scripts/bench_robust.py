#!/usr/bin/env python3
"""Accuracy on data as real robots produce it: outlier stations and length units, ours beside
the reference solvers, through the shipped command line.

Usage: bench_robust.py HANDEYE [--seeds N] [--stations N]

For each seed, `HANDEYE generate` writes a protocol data set (15 stations); each case corrupts
a copy of it and every method calibrates it with `HANDEYE calibrate --truth`:
  clean            the data as generated
  gross x1         one station's robot x translation shifted by 2 m
  gross 1e6        one station's robot x translation shifted by 10^6 m
  flipped camera   one station's camera rotation turned by 30 deg about its optical axis
  mild             one station's robot x translation shifted by 0.05 m
  three gross      three stations: +0.5 m, a 30 deg camera turn, -1000 m
  millimetres      the clean data with every translation in millimetres (errors in metres)
Reference for the corrupted cases: our refined result on the same data without the corrupted
stations. Prints median rotation (deg) and translation (mm) errors per case and method, and
the ratio to the reference for ours.
"""

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile

METHODS = ["refined", "joint", "tsai", "park", "daniilidis", "visp"]


def read_tum(path):
    rows = []
    with open(path) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            rows.append([float(x) for x in line.split()])
    return rows


def write_tum(path, rows):
    with open(path, "w") as f:
        for r in rows:
            f.write("%.6f " % r[0] + " ".join("%.17g" % x for x in r[1:]) + "\n")


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz]


def turn_camera(row, angle):
    # T_cam_target rotated about the camera's z axis: R <- Rz(angle) R.
    q = [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]
    out = list(row)
    out[4:8] = quat_mul(q, row[4:8])
    rx = math.cos(angle) * row[1] - math.sin(angle) * row[2]
    ry = math.sin(angle) * row[1] + math.cos(angle) * row[2]
    out[1], out[2] = rx, ry
    return out


def write_truth_in_mm(src, dst):
    with open(src) as f:
        doc = json.load(f)
    for key in ("T_ee_cam", "T_base_cam"):
        if key in doc:
            doc[key]["translation"] = [1000.0 * x for x in doc[key]["translation"]]
            for row in range(3):
                doc[key]["matrix"][row][3] *= 1000.0
    with open(dst, "w") as f:
        json.dump(doc, f)


def calibrate(handeye, robot, camera, truth, method):
    p = subprocess.run([handeye, "calibrate", "--base-T-ee", robot, "--cam-T-target", camera,
                        "--truth", truth, "--method", method],
                       capture_output=True, text=True)
    m = re.search(r"rotation error ([0-9.]+) deg, translation error ([0-9.]+) mm", p.stdout)
    if not m:
        return None
    return float(m.group(1)), float(m.group(2))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("handeye")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--stations", type=int, default=15)
    args = ap.parse_args()
    cases = ["clean", "gross x1", "gross 1e6", "flipped camera", "mild", "three gross",
             "millimetres"]
    errors = {(c, m): [] for c in cases for m in METHODS + ["reference"]}
    with tempfile.TemporaryDirectory() as work:
        for seed in range(1, args.seeds + 1):
            d = os.path.join(work, str(seed))
            subprocess.run([args.handeye, "generate", "--out", d, "--seed", str(seed),
                            "--stations", str(args.stations)], check=True, capture_output=True)
            robot = read_tum(os.path.join(d, "base_T_ee.tum"))
            camera = read_tum(os.path.join(d, "cam_T_target.tum"))
            truth = os.path.join(d, "truth.json")
            bad = seed % args.stations
            for case in cases:
                r = [list(x) for x in robot]
                c = [list(x) for x in camera]
                drop = []
                if case == "gross x1":
                    r[bad][1] += 2.0; drop = [bad]
                elif case == "gross 1e6":
                    r[bad][1] += 1e6; drop = [bad]
                elif case == "flipped camera":
                    c[bad] = turn_camera(c[bad], math.radians(30)); drop = [bad]
                elif case == "mild":
                    r[bad][1] += 0.05; drop = [bad]
                elif case == "three gross":
                    r[1][1] += 0.5
                    c[7] = turn_camera(c[7], math.radians(30))
                    r[12][1] -= 1e3
                    drop = [1, 7, 12]
                elif case == "millimetres":
                    for row in r + c:
                        row[1:4] = [1000.0 * x for x in row[1:4]]
                rp, cp = os.path.join(d, "r.tum"), os.path.join(d, "c.tum")
                write_tum(rp, r)
                write_tum(cp, c)
                case_truth = truth
                if case == "millimetres":
                    case_truth = os.path.join(d, "truth_mm.json")
                    write_truth_in_mm(truth, case_truth)
                for m in METHODS:
                    e = calibrate(args.handeye, rp, cp, case_truth, m)
                    if e and case == "millimetres":
                        e = (e[0], e[1] / 1000.0)  # printed in "mm" of millimetre data
                    errors[(case, m)].append(e)
                if drop:
                    keep = [i for i in range(len(r)) if i not in drop]
                    write_tum(rp, [r[i] for i in keep])
                    write_tum(cp, [c[i] for i in keep])
                    errors[(case, "reference")].append(
                        calibrate(args.handeye, rp, cp, truth, "refined"))

    def med(values, k):
        good = [v[k] for v in values if v is not None]
        failed = len(values) - len(good)
        if not good:
            return "failed"
        s = "%.4g" % statistics.median(good)
        return s + (" (%d failed)" % failed if failed else "")

    print("Median errors over %d seeds, %d stations (rotation deg / translation mm)\n"
          % (args.seeds, args.stations))
    print("| case | " + " | ".join(METHODS) + " | ours vs reference |")
    print("|---|" + "---|" * (len(METHODS) + 1))
    for case in cases:
        cells = []
        for m in METHODS:
            cells.append(med(errors[(case, m)], 0) + " / " + med(errors[(case, m)], 1))
        ratio = "—"
        ref = [v for v in errors[(case, "reference")] if v is not None]
        ours = [v for v in errors[(case, "refined")] if v is not None]
        if case == "millimetres":
            clean = [v for v in errors[("clean", "refined")] if v is not None]
            ref = clean
        if ref and ours:
            ratio = "%.2fx / %.2fx" % (statistics.median(v[0] for v in ours) /
                                       statistics.median(v[0] for v in ref),
                                       statistics.median(v[1] for v in ours) /
                                       statistics.median(v[1] for v in ref))
        print("| %s | %s | %s |" % (case, " | ".join(cells), ratio))


if __name__ == "__main__":
    sys.exit(main())
