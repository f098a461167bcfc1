#!/usr/bin/env python3
"""Independent check of bodyshape's rasteriser against OpenCV.

For each sample folder written by `bodyshape synth --render mask --mesh`, every
triangle of mesh.obj is projected with the sample's cameras and filled with
cv2.fillConvexPoly (sub-pixel coordinates, shift = 8). OpenCV fills every pixel an
edge touches, so:
  - bodyshape's mask must lie inside OpenCV's fill;
  - OpenCV's fill must lie inside bodyshape's mask dilated by one pixel;
  - the area difference must stay below the outline's length in pixels.
Exits non-zero with a message naming the sample and view on any violation.
"""
import json
import sys
from pathlib import Path

import cv2
import numpy as np

SHIFT = 8


def read_obj(path):
    v, f = [], []
    for line in open(path):
        w = line.split()
        if not w:
            continue
        if w[0] == "v":
            v.append([float(x) for x in w[1:4]])
        elif w[0] == "f":
            f.append([int(x.split("/")[0]) - 1 for x in w[1:4]])
    return np.array(v), np.array(f)


def project(cam, x):
    r = np.array(cam["rotation"], dtype=float)
    c = np.array(cam["position"], dtype=float)
    p = (x - c) @ r.T
    u = cam["fx"] * p[:, 0] / p[:, 2] + cam["cx"]
    v = cam["fy"] * p[:, 1] / p[:, 2] + cam["cy"]
    return u, v


def check(sample):
    truth = json.loads((sample / "truth.json").read_text())
    verts, faces = read_obj(sample / "mesh.obj")
    for name, cam in truth["cameras"]["views"].items():
        ours = cv2.imread(str(sample / f"mask_{name}.png"), cv2.IMREAD_GRAYSCALE) > 127
        u, v = project(cam, verts)
        # OpenCV puts pixel centres at integers; bodyshape at i + 0.5.
        pts = np.stack([(u - 0.5) * (1 << SHIFT), (v - 0.5) * (1 << SHIFT)], axis=1).round().astype(np.int32)
        theirs = np.zeros((cam["height"], cam["width"]), np.uint8)
        for tri in faces:
            cv2.fillConvexPoly(theirs, pts[tri], 255, lineType=cv2.LINE_8, shift=SHIFT)
        theirs = theirs > 0
        dilated = cv2.dilate(ours.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        outside = np.count_nonzero(ours & ~theirs)
        beyond = np.count_nonzero(theirs & ~dilated)
        contours, _ = cv2.findContours(ours.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        outline = sum(cv2.arcLength(c, True) for c in contours)
        diff = abs(int(np.count_nonzero(theirs)) - int(np.count_nonzero(ours)))
        print(f"{sample.name}/{name}: ours {np.count_nonzero(ours)} px, opencv {np.count_nonzero(theirs)} px, "
              f"outside opencv {outside}, opencv beyond dilated {beyond}, |Δarea| {diff} < outline {outline:.0f}")
        if outside or beyond or diff >= outline:
            sys.exit(f"{sample}/mask_{name}.png disagrees with OpenCV")


def main():
    root = Path(sys.argv[1])
    samples = sorted(p for p in root.iterdir() if (p / "truth.json").exists())
    if not samples:
        sys.exit(f"{root}: no samples (run bodyshape synth --render mask --mesh first)")
    for s in samples:
        check(s)
    print(f"OpenCV check passed on {len(samples)} samples")


if __name__ == "__main__":
    main()
