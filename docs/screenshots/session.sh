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
  # Zoom into the R a million times (wheel notches of 1.2).
  xdotool mousemove 520 330
  for _ in $(seq 1 76); do xdotool click 4; done
  xdotool key b
  xdotool mousemove 450 330 mousedown 1 mousemove 520 360 mousemove 600 330 mouseup 1
  shot editor-deep-zoom 2
  xdotool key Home
  # Undo three times.
  xdotool key ctrl+z ctrl+z ctrl+z
  shot editor-undo 2
  kill $pid
' "$bin" "$out" "$work"
rm -rf "$work"
ls -la $out/*.png
