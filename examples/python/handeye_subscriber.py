#!/usr/bin/env python3
"""Prints what handeyed publishes, one line per estimate: a subscriber outside the C++ tree.

Live:      handeye_subscriber.py [--url udpm://239.255.76.67:7667?ttl=0] [--count N]
From a log handeyed recorded (--record): handeye_subscriber.py --log published.lcm

Needs the LCM Python module (PyPI `lcm`, or LCM's own build) and the generated types on
PYTHONPATH: build/lcmtypes/python in a build tree, lib/python3/dist-packages when installed.
Exit status 0 when at least one estimate was received, 3 when none, 2 for bad arguments.
"""

import argparse
import math
import sys

import lcm

from handeye import conditioning_t, estimate_t, status_t

STATUS = {
    estimate_t.STATUS_INITIALISING: "initialising",
    estimate_t.STATUS_PARTIAL: "partial",
    estimate_t.STATUS_CONVERGED: "converged",
    estimate_t.STATUS_DEGRADED: "degraded",
}


def block_sigma(covariance, first):
    """sqrt of the trace of a 3x3 diagonal block of the row-major 6x6 covariance."""
    trace = sum(covariance[6 * (first + k) + first + k] for k in range(3))
    return math.sqrt(trace) if math.isfinite(trace) and trace >= 0.0 else float("nan")


class Printer:
    def __init__(self):
        self.estimates = 0
        self.undecodable = 0
        self.pending = None  # the estimate waiting for its conditioning_t
        self.last_status = None

    def estimate(self, channel, data):
        try:
            e = estimate_t.decode(data)
        except ValueError:
            self.undecodable += 1
            return
        self.flush()
        self.pending = e
        self.estimates += 1

    def conditioning(self, channel, data):
        try:
            c = conditioning_t.decode(data)
        except ValueError:
            self.undecodable += 1
            return
        if self.pending is not None and self.pending.sequence == c.sequence:
            self.print_estimate(self.pending, c)
            self.pending = None

    def status(self, channel, data):
        try:
            s = status_t.decode(data)
        except ValueError:
            self.undecodable += 1
            return
        key = (s.estimate_status, s.note, s.paused)
        if key != self.last_status:
            print(f"status {STATUS.get(s.estimate_status, '?')}: {s.stations} stations, "
                  f"{s.frames_received} frames ({s.frames_dropped} dropped)"
                  + (f"; {s.note}" if s.note else ""), flush=True)
        self.last_status = key

    def flush(self):
        if self.pending is not None:
            self.print_estimate(self.pending, None)
        self.pending = None

    @staticmethod
    def print_estimate(e, c):
        line = (f"#{e.sequence} {STATUS.get(e.status, '?')}, {e.stations_used} stations used "
                f"({e.stations_rejected} rejected)")
        if e.status != estimate_t.STATUS_INITIALISING:
            t = [1000.0 * v for v in e.translation]
            w, x, y, z = e.quaternion
            sr = math.degrees(block_sigma(e.covariance, 0))
            st = 1000.0 * block_sigma(e.covariance, 3)
            line += (f"  t [{t[0]:.2f} {t[1]:.2f} {t[2]:.2f}] mm"
                     f"  q_xyzw [{x:.4f} {y:.4f} {z:.4f} {w:.4f}]"
                     f"  sigma {sr:.3f} deg {st:.2f} mm")
        if c is not None and c.next_rotation_angle_rad > 0.0:
            a = c.next_rotation_axis_ee
            line += (f"  next: {math.degrees(c.next_rotation_angle_rad):.0f} deg about ee "
                     f"[{a[0]:.2f} {a[1]:.2f} {a[2]:.2f}]")
        print(line, flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="udpm://239.255.76.67:7667?ttl=0", help="LCM URL")
    parser.add_argument("--log", help="read this LCM log instead of the bus")
    parser.add_argument("--count", type=int, default=0, help="stop after N estimates (0: never)")
    parser.add_argument("--timeout", type=float, default=0.0,
                        help="live: stop after this many seconds without a message (0: never)")
    parser.add_argument("--prefix", default="HANDEYE_", help="channel prefix of handeyed")
    args = parser.parse_args()

    printer = Printer()
    handlers = {
        args.prefix + "ESTIMATE": printer.estimate,
        args.prefix + "CONDITIONING": printer.conditioning,
        args.prefix + "STATUS": printer.status,
    }
    if args.log:
        try:
            log = lcm.EventLog(args.log, "r")
        except (IOError, OSError) as error:
            print(f"handeye_subscriber: {args.log}: {error}", file=sys.stderr)
            return 2
        for event in log:
            handler = handlers.get(event.channel)
            if handler is not None:
                handler(event.channel, event.data)
            if args.count and printer.estimates >= args.count:
                break
    else:
        bus = lcm.LCM(args.url)
        for channel, handler in handlers.items():
            bus.subscribe(channel, handler)
        idle = 0.0
        try:
            while not (args.count and printer.estimates >= args.count):
                if bus.handle_timeout(100) > 0:
                    idle = 0.0
                else:
                    idle += 0.1
                    if args.timeout and idle >= args.timeout:
                        break
        except KeyboardInterrupt:
            pass
    printer.flush()
    print(f"handeye_subscriber: {printer.estimates} estimates, {printer.undecodable} undecodable")
    return 0 if printer.estimates > 0 else 3


if __name__ == "__main__":
    sys.exit(main())
