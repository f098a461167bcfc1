#!/usr/bin/env bash
# Renders a few samples and checks the masks against OpenCV (installed into a
# virtual environment under target/ when missing).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/opencv-venv
if ! "$venv/bin/python" -c "import cv2, numpy" >/dev/null 2>&1; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet opencv-python-headless numpy
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cargo run --release --quiet -- synth --n 3 --seed 11 --render mask --mesh --camera-jitter --out "$out/data"
"$venv/bin/python" scripts/check_raster_opencv.py "$out/data"
