#!/usr/bin/env bash
# Writes docs/commands.md from the binary's own --help, so the reference cannot drift
# from the flags: scripts/commands_doc.sh [path/to/bodyshape].
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-target/release/bodyshape}
[ -x "$bin" ] || cargo build --release --quiet
out=docs/commands.md
tmp=$(mktemp)
{
  echo "# Commands"
  echo
  echo "Every command's flags as \`bodyshape COMMAND --help\` prints them (written by"
  echo "\`scripts/commands_doc.sh\`). The README shows the common uses; flags under"
  echo "\"Validation (research) options\" measure the method and are not needed to use it."
  echo "What each command's figures were measured on is in [log/](log/)."
  for cmd in estimate serve weight-change reshape measure body "model sample" demo synth train eval \
             weight-change-eval reshape-eval register register-eval "model build" "model eval" "assets build" bench; do
    anchor=${cmd// /-}
    echo
    echo "## \`$cmd\`"
    echo
    echo '```text'
    # shellcheck disable=SC2086
    "$bin" $cmd --help | sed -e 's/[[:space:]]*$//'
    echo '```'
  done
} >"$tmp"
mv "$tmp" "$out"
echo "wrote $out"
