#!/usr/bin/env python3
"""Masks of a mesh rendered by OpenCV, independently of bodyshape's rasteriser.

    render_opencv_masks.py MESH.obj CAMERAS.json OUTDIR [--supersample N] [--place]

Every triangle is projected with each view of CAMERAS.json (CONVENTIONS.md) and
filled with cv2.fillConvexPoly at N× the camera's resolution; a pixel is body when
at least half of it is covered (N = 8, the default, is within ~0.1 px of sampling
pixel centres; N = 1 is OpenCV's plain fill, which takes every pixel an edge
touches). --place first stands the mesh on y = 0 with its vertex mean at x = z = 0
and writes it as OUTDIR/placed.obj. Writes OUTDIR/mask_<view>.png.
"""
import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from check_raster_opencv import project, read_obj

SHIFT = 4


def render(v, f, cam, n):
    u, w = project(cam, v)
    # Pixel (i, j) of the N× image covers [i, i+1)/N; OpenCV puts its centre at i.
    pts = np.stack([(u * n - 0.5) * (1 << SHIFT), (w * n - 0.5) * (1 << SHIFT)], axis=1).round().astype(np.int32)
    img = np.zeros((cam["height"] * n, cam["width"] * n), np.uint8)
    for tri in f:
        cv2.fillConvexPoly(img, pts[tri], 255, lineType=cv2.LINE_8, shift=SHIFT)
    cover = cv2.resize(img.astype(np.float32) / 255.0, (cam["width"], cam["height"]), interpolation=cv2.INTER_AREA)
    return ((cover >= 0.5) * 255).astype(np.uint8)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh")
    ap.add_argument("cameras")
    ap.add_argument("out")
    ap.add_argument("--supersample", type=int, default=8)
    ap.add_argument("--place", action="store_true")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    v, f = read_obj(a.mesh)
    if a.place:
        v[:, 1] -= v[:, 1].min()
        v[:, 0] -= v[:, 0].mean()
        v[:, 2] -= v[:, 2].mean()
        with open(out / "placed.obj", "w") as o:
            o.writelines(f"v {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}\n" for p in v)
            o.writelines(f"f {t[0] + 1} {t[1] + 1} {t[2] + 1}\n" for t in f)
    for name, cam in json.loads(Path(a.cameras).read_text())["views"].items():
        cv2.imwrite(str(out / f"mask_{name}.png"), render(v, f, cam, a.supersample))


if __name__ == "__main__":
    main()
