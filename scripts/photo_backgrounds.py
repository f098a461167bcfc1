#!/usr/bin/env python3
"""Photos bodyshape's own renderer does not make: each synthetic person (the renderer's
photo where its mask is the body) put in front of a background drawn here, or the photo
with sensor noise added, to check the automatic segmentation (no plate) on pictures
unlike its own.

    photo_backgrounds.py SRC DST KIND SEED

SRC holds `bodyshape synth --render mask,photo` samples; DST gets the same folders with
photo_<view>.png replaced (mask_<view>.png, cameras.json and truth.json copied). KIND:
  noise:S  the photo itself plus Gaussian noise of S grey levels (a dim room, high ISO);
  room     a wall and a floor, a dark skirting line between them, a door frame from the
           top down to the floor, three sharp-edged posters or pieces of furniture, noise 2;
  tiles    40 px tiles in two close colours with darker 2 px grout lines, noise 2;
  jpeg:Q   the photo itself saved as JPEG of quality Q (OpenCV's encoder, 4:2:0 chroma),
           as photo_<view>.jpg: a phone's picture.
Every draw comes from SEED (numpy's default generator)."""
import os
import shutil
import sys

import cv2
import numpy as np


def room(rng, w, h):
    wall, floor = rng.uniform(60, 220, 3), rng.uniform(40, 200, 3)
    img = np.empty((h, w, 3))
    img[:] = wall
    line = int(rng.uniform(0.64, 0.72) * h)
    img[line:] = floor
    img[line - 4:line] = wall * 0.6
    for _ in range(3):
        x0, y0 = int(rng.uniform(0, w - 120)), int(rng.uniform(0.1, 0.6) * h)
        img[y0:y0 + int(rng.uniform(60, 250)), x0:x0 + int(rng.uniform(60, 200))] = rng.uniform(0, 255, 3)
    x = int(rng.uniform(20, 120))
    img[:line, x:x + 15] = wall * 0.5
    return img


def tiles(rng, w, h):
    a = rng.uniform(60, 200, 3)
    b = a + rng.uniform(-25, 25, 3)
    yy, xx = np.mgrid[0:h, 0:w]
    t = ((yy // 40 + xx // 40) % 2)[..., None]
    img = a * (1 - t) + b * t
    img[(yy % 40 < 2) | (xx % 40 < 2)] = a * 0.7
    return img


def main():
    src, dst, kind, seed = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    rng = np.random.default_rng(seed)
    for case in sorted(os.listdir(src)):
        d = os.path.join(src, case)
        if not os.path.isfile(os.path.join(d, "truth.json")):
            continue
        o = os.path.join(dst, case)
        os.makedirs(o, exist_ok=True)
        for f in os.listdir(d):
            if f.startswith("photo_") and f.endswith(".png"):
                view = f[len("photo_"):-len(".png")]
                photo = cv2.imread(os.path.join(d, f)).astype(float)
                body = cv2.imread(os.path.join(d, f"mask_{view}.png"), cv2.IMREAD_GRAYSCALE) > 127
                h, w = body.shape
                if kind.startswith("jpeg:"):
                    out = photo
                elif kind.startswith("noise:"):
                    out = photo + rng.normal(0, float(kind[len("noise:"):]), photo.shape)
                else:
                    background = {"room": room, "tiles": tiles}[kind](rng, w, h)[..., ::-1]
                    out = np.where(body[..., None], photo, background) + rng.normal(0, 2, photo.shape)
                if kind.startswith("jpeg:"):
                    quality = [cv2.IMWRITE_JPEG_QUALITY, int(kind[len("jpeg:"):])]
                    cv2.imwrite(os.path.join(o, f"photo_{view}.jpg"), photo.astype(np.uint8), quality)
                    shutil.copy(os.path.join(d, f"mask_{view}.png"), o)
                    continue
                cv2.imwrite(os.path.join(o, f), np.clip(out, 0, 255).round().astype(np.uint8))
                shutil.copy(os.path.join(d, f"mask_{view}.png"), o)
        for f in ("cameras.json", "truth.json"):
            shutil.copy(os.path.join(d, f), o)


if __name__ == "__main__":
    main()
