"""Push one parameter to every blimp, then print a few telemetry samples (docs/api.md).

    python3 push_and_watch.py                       # the station on the default socket
    python3 push_and_watch.py /path/to/station.sock

Needs only the package (``pip install ./python``), no other dependency.
"""

import sys

import mochi_swarm


def main(argv):
    station = mochi_swarm.Station(argv[1] if len(argv) > 1 else None, name="push_and_watch.py")

    report = station.param_set({"kpz": 1.1}, blimps="all", commit=True)
    for r in report.results:
        print("push", r.blimp, r.outcome, r.reason or "")

    with station.subscribe(rate_hz=5) as snapshots:
        for n, snap in enumerate(snapshots):
            for b in snap.blimps:
                t = b.telemetry
                height, yaw = (t.height, t.yaw) if t else (0.0, 0.0)
                print("telemetry", b.label, b.mode, "height %.2f yaw %.2f" % (height, yaw))
            if n == 2:
                break
    return 0 if report.all_ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
