#!/usr/bin/env python3
"""The colour-family balloon detector of mochi-perception, written as a numpy user would:
vectorised over pixels and cells, no Python loop over either (the only loops are over frames
and over label-propagation sweeps).

Same algorithm as the Rust crate: per-pixel sRGB -> CIE L*a*b* (D65), per-cell mean, squared
Mahalanobis distance with the inverse covariance, luminance gate, log-odds filter, largest
4-connected cluster of on-cells.

usage: numpy_balloon.py FRAME.rgb PARAMS.json  ->  prints {"fps", "cx", "cy", "cells"}
FRAME.rgb: raw RGB888 bytes, PARAMS.json: written by benches/perception.rs.
"""
import json
import sys
import time

import numpy as np

M = np.array([[0.4124564, 0.3575761, 0.1804375],
              [0.2126729, 0.7151522, 0.0721750],
              [0.0193339, 0.1191920, 0.9503041]], dtype=np.float32)
WHITE = np.array([0.95047, 1.0, 1.08883], dtype=np.float32)


def srgb_to_lab(img):
    c = img.astype(np.float32) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    xyz = (lin @ M.T) / WHITE
    f = np.where(xyz > 216.0 / 24389.0, np.cbrt(xyz), xyz * (841.0 / 108.0) + 4.0 / 29.0)
    L = 116.0 * f[..., 1] - 16.0
    a = 500.0 * (f[..., 0] - f[..., 1])
    b = 200.0 * (f[..., 1] - f[..., 2])
    return L, a, b


def cell_means(ch, g):
    rows, cols, cw, chh, x0, y0 = g["rows"], g["cols"], g["cell_w"], g["cell_h"], g["x0"], g["y0"]
    crop = ch[y0:y0 + rows * chh, x0:x0 + cols * cw]
    return crop.reshape(rows, chh, cols, cw).mean(axis=(1, 3))


class Detector:
    def __init__(self, p):
        self.g = p["grid"]
        f = p["filter"]
        self.fams = p["families"]
        logit = lambda q: np.log(q / (1 - q))
        self.l_hit = np.log(f["p_det"] / f["p_false_alarm"])
        self.l_miss = np.log((1 - f["p_det"]) / (1 - f["p_false_alarm"]))
        self.l_on = logit(f["p_on"])
        self.decay, self.clamp = f["decay"], f["clamp"]
        self.L = np.full((self.g["rows"], self.g["cols"]), logit(f["prior"]), dtype=np.float32)
        self.idx = np.arange(1, self.g["rows"] * self.g["cols"] + 1).reshape(self.L.shape)
        rr, cc = np.mgrid[0:self.g["rows"], 0:self.g["cols"]]
        self.rr, self.cc = rr, cc

    def detect(self, img):
        Lp, ap, bp = srgb_to_lab(img)
        Lm, am, bm = (cell_means(x, self.g) for x in (Lp, ap, bp))
        hit = np.zeros(Lm.shape, dtype=bool)
        for fam in self.fams:  # families, not cells
            da, db = am - fam["mean"][0], bm - fam["mean"][1]
            S = fam["inv_cov"]
            d2 = da * (S[0][0] * da + S[0][1] * db) + db * (S[1][0] * da + S[1][1] * db)
            hit |= (d2 <= fam["max_distance"] ** 2) & (Lm >= fam["l_min"]) & (Lm <= fam["l_max"])
        self.L = np.clip(self.decay * self.L + np.where(hit, self.l_hit, self.l_miss),
                         -self.clamp, self.clamp)
        on = self.L > self.l_on
        # 4-connected labelling by max-label propagation (vectorised sweeps).
        lab = np.where(on, self.idx, 0)
        while True:
            p = np.pad(lab, 1)
            nb = np.maximum.reduce([p[1:-1, 1:-1], p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])
            new = np.where(on, nb, 0)
            if np.array_equal(new, lab):
                break
            lab = new
        if not on.any():
            return None
        counts = np.bincount(lab.ravel())
        counts[0] = 0
        best = counts.argmax()
        sel = lab == best
        r, c = self.rr[sel].mean(), self.cc[sel].mean()
        g = self.g
        return (g["x0"] + (c + 0.5) * g["cell_w"], g["y0"] + (r + 0.5) * g["cell_h"], int(sel.sum()))


def main():
    raw, params = sys.argv[1], sys.argv[2]
    p = json.load(open(params))
    img = np.fromfile(raw, dtype=np.uint8).reshape(p["height"], p["width"], 3)
    det = Detector(p)
    for _ in range(10):
        det.detect(img)
    n = p.get("frames", 300)
    t = time.perf_counter()
    for _ in range(n):
        res = det.detect(img)
    dt = time.perf_counter() - t
    cx, cy, cells = res if res else (float("nan"), float("nan"), 0)
    print(json.dumps({"fps": n / dt, "cx": cx, "cy": cy, "cells": cells}))


if __name__ == "__main__":
    main()
