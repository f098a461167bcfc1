#!/usr/bin/env bash
# Bodies and masks bodyshape did not make itself: MakeHuman phenotypes at the edges
# of the macro ranges (`bodyshape body`, A-pose), rendered by OpenCV
# (scripts/render_opencv_masks.py) for the default rig, then `estimate`d. Prints one
# line per body: the truth's height and volume, and the estimate's errors.
#   scripts/check_external_bodies.sh [SUPERSAMPLE [ESTIMATE FLAGS...]]
#   (8: coverage ≥ ½; 1: OpenCV's plain fill; e.g. `8 --mask-offset off`)
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-8}
shift || true
venv=target/opencv-venv
if ! "$venv/bin/python" -c "import cv2, numpy" >/dev/null 2>&1; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet opencv-python-headless numpy
fi
cargo build --release --quiet
bs=target/release/bodyshape
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$bs" synth --n 1 --seed 0 --out "$out/rig" >/dev/null 2>&1
rig="$out/rig/000000/cameras.json"
for ph in gender=1,weight=1,muscle=0 gender=0,weight=1,muscle=0 gender=1,weight=0,muscle=0 \
  gender=0,weight=0,height=0 gender=1,weight=0.5,muscle=1,height=1 gender=0,weight=0.8,age=1 \
  gender=1,age=0.2,height=0 gender=0.5,weight=1,muscle=1; do
  d="$out/$ph"
  "$bs" body --phenotype "$ph" --pose a-pose --out "$d.obj" >/dev/null 2>&1
  "$venv/bin/python" scripts/render_opencv_masks.py "$d.obj" "$rig" "$d" --place --supersample "$n"
  "$bs" measure "$d/placed.obj" --json >"$d/truth.json"
  if ! "$bs" estimate --front "$d/mask_front.png" --side "$d/mask_side.png" --cameras "$rig" --out "$d/est" "$@" \
    >/dev/null 2>"$d/err"; then
    echo "$ph: $(tail -1 "$d/err")"
    continue
  fi
  python3 - "$ph" "$d/truth.json" "$d/est/result.json" <<'PY'
import json, sys
ph, t, r = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3]))
mm = lambda k: (r[k] - t[k]) * 1e3
iou = " ".join(f"{v:.3f}" for v in r["fit"]["silhouette_iou"].values())
print(f"{ph:38s} height {t['height_m']:.3f} m {mm('height_m'):+5.1f} mm, volume {t['volume_l']:5.1f} L "
      f"{(r['volume_l'] / t['volume_l'] - 1) * 100:+5.2f}%, chest {mm('chest_circ_m'):+5.1f}, "
      f"waist {mm('waist_circ_m'):+5.1f}, hip {mm('hip_circ_m'):+5.1f} mm; IoU {iou}"
      + (f"; mask offset {r['fit']['mask_offset_px']:+.2f} px" if "mask_offset_px" in r["fit"] else "")
      + (f" (read {r['fit']['mask_offset_seen_px']:+.2f})" if "mask_offset_seen_px" in r["fit"] else ""))
PY
done
