#!/usr/bin/env bash
# Documented check of a report page (issue 8): render it in headless Chromium, no network, and
# write a PNG screenshot to look at. Needs Debian's chromium (`apt-get install chromium`).
#   scripts/report-screenshot.sh [PAGE] [OUT]        (WIDTH=1400 sets the window's width in px,
#   HEIGHT its height; FRAGMENT='step=11' opens the page at that #fragment, e.g. a replay's step)
# Defaults: reports/reference/index.html -> reports/reference/screenshot.png, 1500 px wide
set -euo pipefail
page=${1:-reports/reference/index.html}
out=${2:-$(dirname "$page")/screenshot.png}
command -v chromium >/dev/null || { echo "chromium not found (apt-get install chromium)" >&2; exit 1; }
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync \
  --user-data-dir="$profile" --window-size="${WIDTH:-1500},${HEIGHT:-2400}" \
  --screenshot="$out" "file://$(realpath "$page")${FRAGMENT:+#$FRAGMENT}" 2>/dev/null
echo "$out"
