#!/usr/bin/env bash
# The browser test of `bodyshape serve`'s page: headless Chromium uploads the demo's
# photos through the form, waits for the result, checks the measurement table, the
# overlays and the 3D view, and screenshots the page to target/browser-test/serve.png.
# `--refresh` also copies the screenshot to docs/images/serve.png (the committed one).
# Installs what it needs when missing: Debian's chromium (apt) and playwright-core
# (npm, into target/browser-test; it drives the system's Chromium, downloads none).
set -euo pipefail
cd "$(dirname "$0")/.."
refresh=0
[ "${1:-}" = --refresh ] && refresh=1
bin=target/release/bodyshape
[ -x "$bin" ] || cargo build --release --quiet
if ! command -v chromium >/dev/null 2>&1; then
  sudo_=""
  [ "$(id -u)" = 0 ] || sudo_=sudo
  $sudo_ apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive $sudo_ apt-get install -y -qq chromium >/dev/null
fi
work=target/browser-test
mkdir -p "$work"
cp scripts/browser/package.json scripts/browser/browser_test.mjs "$work/"
if [ ! -d "$work/node_modules/playwright-core" ]; then
  (cd "$work" && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm install --no-audit --no-fund --silent >/dev/null)
fi
tmp=$(mktemp -d)
server=""
cleanup() {
  [ -n "$server" ] && kill "$server" 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
"$bin" demo --out "$tmp/demo" >/dev/null
"$bin" serve --addr 127.0.0.1:0 >"$tmp/serve.out" 2>/dev/null &
server=$!
for _ in $(seq 1 100); do
  grep -q "listening on" "$tmp/serve.out" 2>/dev/null && break
  sleep 0.1
done
url=$(sed -n 's/^listening on //p' "$tmp/serve.out")
[ -n "$url" ] || { echo "the server did not start" >&2; exit 1; }
node "$work/browser_test.mjs" "$url" "$tmp/demo" "$work/serve.png"
echo "screenshot: $work/serve.png"
if [ "$refresh" = 1 ]; then
  mkdir -p docs/images
  cp "$work/serve.png" docs/images/serve.png
  echo "refreshed docs/images/serve.png"
fi
