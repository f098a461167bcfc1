#!/usr/bin/env bash
# Runs `bodyshape demo` in a scratch folder and screenshots its report.html with
# headless Chromium (Debian's chromium package, installed when missing), then checks
# that the page shows its images and the measurement table.
# Usage: scripts/report_screenshot.sh [OUT.png]   (default docs/images/report.png)
set -euo pipefail
cd "$(dirname "$0")/.."
out="$(realpath -m "${1:-docs/images/report.png}")"
if ! command -v chromium >/dev/null 2>&1; then
  echo "installing Debian's chromium (headless screenshots)" >&2
  if [ "$(id -u)" = 0 ]; then apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium
  else sudo apt-get update -q && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; fi
fi
cargo build --release -q
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
(cd "$work" && "$OLDPWD/target/release/bodyshape" demo >/dev/null)
report="$work/demo-out/estimate/report.html"
test -s "$report"
# The page is self-contained: no network addresses, images inline.
if grep -Eq '(src|href)="(https?:)?//' "$report"; then echo "report.html refers to the network" >&2; exit 1; fi
images=$(grep -o '<img ' "$report" | wc -l)
rows=$(grep -o '<tr><td>' "$report" | wc -l)
[ "$images" -ge 7 ] || { echo "report.html shows $images images, expected ≥ 7" >&2; exit 1; }
[ "$rows" -ge 10 ] || { echo "report.html has $rows measurement rows, expected ≥ 10" >&2; exit 1; }
mkdir -p "$(dirname "$out")"
chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1280,2000 \
  --screenshot="$out" "file://$report" >/dev/null 2>&1
python3 - "$out" <<'PY'
import struct, sys, zlib
# The screenshot is a real, non-blank PNG (not one colour).
data = open(sys.argv[1], 'rb').read()
assert data[:8] == b'\x89PNG\r\n\x1a\n', 'not a PNG'
w, h = struct.unpack('>II', data[16:24])
assert w >= 1000 and h >= 1000, (w, h)
chunks, i = [], 8
while i < len(data):
    n = struct.unpack('>I', data[i:i+4])[0]
    if data[i+4:i+8] == b'IDAT':
        chunks.append(data[i+8:i+8+n])
    i += 12 + n
raw = zlib.decompress(b''.join(chunks))
assert len(set(raw[::97])) > 10, 'blank screenshot'
print(f'{sys.argv[1]}: {w}×{h} screenshot of report.html')
PY
echo "report.html: $images images, $rows measurement rows"
