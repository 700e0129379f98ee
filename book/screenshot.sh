#!/usr/bin/env bash
# Render built pages as a reader sees them (headless Chromium, offline, file://).
#   book/screenshot.sh OUTDIR [PAGE[:HEIGHT] ...]     e.g. book/screenshot.sh /tmp/shots intro:1800
# Needs Debian's chromium (apt-get install -y chromium); not used by the build.
set -euo pipefail
out=${1:?usage: book/screenshot.sh OUTDIR [PAGE[:HEIGHT] ...]}; shift
html="$(cd "$(dirname "$0")" && pwd)/_build/html"
mkdir -p "$out"
pages=("$@"); [ ${#pages[@]} -eq 0 ] && pages=(intro occupation-measures piecewise certificates reproducing)
for p in "${pages[@]}"; do
  name=${p%%:*}; h=${p#*:}; [ "$h" = "$p" ] && h=4000
  profile=$(mktemp -d)
  chromium --headless --no-sandbox --disable-gpu --disable-background-networking \
    --disable-component-update --disable-sync --no-first-run --user-data-dir="$profile" \
    --window-size=1280,"$h" --virtual-time-budget=10000 --hide-scrollbars \
    --screenshot="$out/$name.png" "file://$html/$name.html" >/dev/null 2>&1
  rm -rf "$profile"
  echo "$out/$name.png"
done
