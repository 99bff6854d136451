"""Fly three parameter profiles in turn and keep the telemetry of each.

    python3 sweep.py [--socket PATH] [--seconds 20] [--out sweep/] [--commit] \
        ../../config/params/default.toml ../../config/params/orange.toml ../../config/params/bicopter.toml

For each profile: push it to every blimp (applied, not written to flash unless --commit),
fly it for --seconds, then write each blimp's series (the station's ring buffer since the
push) to ``<out>/<profile>/<blimp>.csv``. The station's own recording has everything too; the
push reports (printed) mark where each profile starts. Needs only the package.
"""

import argparse
import csv
import os
import sys
import time

import mochi_swarm

COLUMNS = ["t_ms", "height", "height_sp", "yaw", "yaw_sp", "forward", "battery_v"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("profiles", nargs="+", help="parameter profiles (TOML)")
    ap.add_argument("--socket", default=None, help="the station's socket (default: as the mochi CLI finds it)")
    ap.add_argument("--seconds", type=float, default=20.0, help="flying time per profile")
    ap.add_argument("--out", default="sweep", help="output folder")
    ap.add_argument("--commit", action="store_true", help="also write each profile to flash")
    args = ap.parse_args(argv)

    station = mochi_swarm.Station(args.socket, name="sweep.py")
    failed = 0
    for path in args.profiles:
        name = os.path.splitext(os.path.basename(path))[0]
        start = station.snapshot().t_ms
        report = station.push_profile(path, blimps="all", commit=args.commit)
        print(f"== {name} ({path}) at station time {start} ms")
        print(report.table())
        failed += sum(1 for r in report.results if not r.ok)
        time.sleep(args.seconds)
        folder = os.path.join(args.out, name)
        os.makedirs(folder, exist_ok=True)
        for b in station.snapshot().blimps:
            points = station.series(b.label, since_ms=start)
            with open(os.path.join(folder, f"{b.label}.csv"), "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(COLUMNS + [f"actuator{i}" for i in range(4)])
                for p in points:
                    w.writerow([getattr(p, c) for c in COLUMNS] + list(p.actuators))
            print(f"   {b.label}: {len(points)} samples -> {folder}/{b.label}.csv")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
