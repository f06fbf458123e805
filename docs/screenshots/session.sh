#!/usr/bin/env bash
# A real editor session under Xvfb, driven with xdotool, screenshotted with ImageMagick:
#   docs/screenshots/session.sh [BINARY]   (writes docs/screenshots/*.png)
# Needs xvfb, xdotool, imagemagick (apt-get install -y xvfb xdotool imagemagick).
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=${1:-target/debug/tripaint}
out=docs/screenshots
work=$(mktemp -d)
python3 $out/figure1.py > "$work/figure1.json"
"$bin" paint "$work/figure1.json" -o "$work/figure1.tri"
XDG_STATE_HOME=$work xvfb-run -a -s "-screen 0 1280x800x24" bash -c '
  set -e
  bin=$0; out=$1; work=$2
  "$bin" "$work/figure1.tri" & pid=$!
  for _ in $(seq 1 120); do xdotool search --name tripaint >/dev/null 2>&1 && break; sleep 0.5; done
  sleep 4
  win=$(xdotool search --name tripaint | head -1)
  xdotool windowfocus $win || true
  shot() { sleep ${2:-1.5}; import -window root "$out/$1.png"; }
  shot editor-figure1
  # Paint a stroke with the soft brush across the letters, screenshot while dragging.
  xdotool key a
  xdotool mousemove 350 620 mousedown 1
  for x in $(seq 350 12 950); do xdotool mousemove $x $((560 + (x % 97) / 3)); done
  shot editor-preview 0.3
  xdotool mouseup 1
  shot editor-stroke 2
  # Wireframe.
  xdotool key w
  shot editor-wireframe
  xdotool key w
  # Zoom into the left edge of the R: 19 clicks (X11 delivers two wheel steps of 1.2 per
  # click here) are a factor 1000; paint across the edge there, then 19 more (a million in
  # all) and paint again.
  xdotool key b
  xdotool mousemove 561 420
  for _ in $(seq 1 19); do xdotool click 4; sleep 0.05; done
  sleep 1
  xdotool mousemove 420 300 mousedown 1
  for x in $(seq 420 10 900); do xdotool mousemove $x $((300 + (x - 420) / 3)); sleep 0.03; done
  xdotool mouseup 1
  shot editor-zoom-1000 3
  xdotool mousemove 561 420
  for _ in $(seq 1 19); do xdotool click 4; sleep 0.05; done
  sleep 1
  xdotool mousemove 500 380 mousedown 1
  for x in $(seq 500 10 640); do xdotool mousemove $x $((380 + (x - 500) / 3)); sleep 0.03; done
  xdotool mouseup 1
  shot editor-deep-zoom 3
  xdotool key Home
  # Undo three times.
  xdotool key ctrl+z; sleep 0.3; xdotool key ctrl+z; sleep 0.3; xdotool key ctrl+z
  shot editor-undo 2
  # Compare the undone-to snapshot with the last one: open the Compare section, switch it on
  # and pick "Changed triangles".
  xdotool mousemove 1100 37 click 1
  sleep 1
  xdotool mousemove 1084 64 click 1
  shot editor-compare 2
  xdotool mousemove 1036 175 click 1
  shot editor-compare-changed 2
  xdotool mousemove 1036 152 click 1
  shot editor-compare-difference 4
  kill $pid
' "$bin" "$out" "$work"
rm -rf "$work"
ls -la $out/*.png
