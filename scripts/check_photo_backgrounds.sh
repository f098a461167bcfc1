#!/usr/bin/env bash
# The automatic segmentation (no background plate) on photos unlike the renderer's
# own: synthetic people (`synth --render mask,photo`) with sensor noise added, in
# front of a room (wall, floor, skirting, door frame, posters) or tiles drawn by
# scripts/photo_backgrounds.py, or saved as JPEG (jpeg:Q), each pair `estimate`d from
# its two photos. Prints per kind: pairs refused, the segmented masks' IoU against
# the renderer's (mean, min), and the volume error of each estimate.
#   scripts/check_photo_backgrounds.sh [N [SEED [KINDS...]]]   (default 6 77 noise:2 noise:4 noise:8 room tiles)
#   BODYSHAPE=path/to/bodyshape runs another build (e.g. an older one) instead of this tree's;
#   KEEP=DIR keeps the pictures and estimates in DIR (a fresh temporary folder otherwise).
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-6}
seed=${2:-77}
shift 2 || shift $# || true
kinds=("$@")
[ ${#kinds[@]} -gt 0 ] || kinds=(noise:2 noise:4 noise:8 room tiles)
venv=target/opencv-venv
if ! "$venv/bin/python" -c "import cv2, numpy" >/dev/null 2>&1; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet opencv-python-headless numpy
fi
bs=${BODYSHAPE:-}
if [ -z "$bs" ]; then
  cargo build --release --quiet
  bs=target/release/bodyshape
fi
if [ -n "${KEEP:-}" ]; then
  out=$KEEP
  mkdir -p "$out"
else
  out=$(mktemp -d)
  trap 'rm -rf "$out"' EXIT
fi
"$bs" synth --n "$n" --seed "$seed" --render mask,photo --out "$out/src" >/dev/null 2>&1
for kind in "${kinds[@]}"; do
  k="$out/${kind//:/_}"
  "$venv/bin/python" scripts/photo_backgrounds.py "$out/src" "$k" "$kind" "$seed"
  for d in "$k"/0*; do
    ext=png
    [ -f "$d/photo_front.jpg" ] && ext=jpg
    "$bs" estimate --front "$d/photo_front.$ext" --side "$d/photo_side.$ext" --cameras "$d/cameras.json" \
      --out "$d/est" >/dev/null 2>"$d/err" || true
  done
  "$venv/bin/python" - "$kind" "$k" <<'PY'
import glob, json, os, sys
import cv2
kind, k = sys.argv[1], sys.argv[2]
ious, vols, refused = [], [], []
for d in sorted(glob.glob(os.path.join(k, "0*"))):
    r = os.path.join(d, "est", "result.json")
    if not os.path.exists(r):
        refused.append(f"{os.path.basename(d)}: {open(os.path.join(d, 'err')).read().strip().splitlines()[-1][:160]}")
        continue
    t = json.load(open(os.path.join(d, "truth.json")))["measurements"]
    vols.append((json.load(open(r))["volume_l"] / t["volume_l"] - 1) * 100)
    for v in ("front", "side"):
        a = cv2.imread(os.path.join(d, "est", f"mask_{v}.png"), 0) > 127
        b = cv2.imread(os.path.join(d, f"mask_{v}.png"), 0) > 127
        ious.append((a & b).sum() / (a | b).sum())
n = len(vols) + len(refused)
line = f"{kind:9s} refused {len(refused)} of {n}"
if ious:
    line += f"; mask IoU {sum(ious) / len(ious):.3f} (min {min(ious):.3f}); volume error %: " + " ".join(f"{v:+.2f}" for v in vols)
print(line)
for r in refused:
    print("   ", r)
PY
done
