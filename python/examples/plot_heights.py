"""Plot height against set-point for every blimp of a recording, to a PNG.

    pip install './python[analysis]'
    python3 plot_heights.py recordings/mochi-20260101-120000.mcap heights.png

Works on a finished recording and on one whose station was killed (it then warns how much
was recovered).
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mochi_swarm.analysis import open_recording, units  # noqa: E402


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    rec = open_recording(argv[1])
    telemetry = {b: df for b, df in rec.frames_by_blimp("telemetry").items() if len(df)}
    if not telemetry:
        print(f"{argv[1]}: no telemetry", file=sys.stderr)
        return 1
    fig, axes = plt.subplots(len(telemetry), 1, sharex=True, squeeze=False, figsize=(10, 2.2 * len(telemetry)))
    for ax, (blimp, df) in zip(axes[:, 0], sorted(telemetry.items())):
        unit = units(df).get("height", "")
        ax.plot(df.index, df["height"], label="height")
        ax.plot(df.index, df["height_sp"], label="set-point", linestyle="--")
        ax.set_ylabel(f"{blimp}\n[{unit}]")
        ax.legend(loc="upper right", fontsize="small")
    axes[-1, 0].set_xlabel("time (UTC)")
    title = f"{argv[1]}" + ("" if rec.complete else " (unfinished)")
    fig.suptitle(title, fontsize="small")
    fig.tight_layout()
    fig.savefig(argv[2], dpi=90)
    print(f"{argv[2]}: {len(telemetry)} blimps, {sum(len(d) for d in telemetry.values())} samples")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
