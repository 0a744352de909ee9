#!/usr/bin/env bash
# The main job on a built-in default: a generated scan-like surface (no external data) is
# simplified into a control, captured as a 3D skin, rebuilt on the control and on an edited
# (scaled, moved) control, and compared with the original, then drawn. Outputs go to ./out/demo.
# Usage: scripts/demo.sh [TRIANGLES]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
triangles=${1:-2000000}
"$here/scripts/setup.sh" >/dev/null
d="$here/build/dermis"
out="$here/out/demo"
mkdir -p "$out"
"$d" generate --triangles "$triangles" -o "$out/scan.ply"
"$d" simplify "$out/scan.ply" --fraction 0.01 -o "$out/control.ply"
"$d" parameterize "$out/scan.ply" --control "$out/control.ply" --subdivide-control 2 -o "$out/scan.skin"
"$d" info "$out/scan.skin" -q --json | tail -n 1
# Eq. 4.5 (the thesis's rebuild) and the exact inverse (the default): the scan back to float precision.
"$d" reconstruct "$out/scan.skin" --control "$out/control.ply" --direction thesis -o "$out/rebuilt.ply"
"$d" compare "$out/rebuilt.ply" "$out/scan.ply"
"$d" reconstruct "$out/scan.skin" --control "$out/control.ply" -o "$out/rebuilt_exact.ply"
"$d" compare "$out/rebuilt_exact.ply" "$out/scan.ply"
# An edited control of the same structure: turned, moved and enlarged; the skin follows it.
"$d" transform "$out/control.ply" --scale 1.2 --rotate 0 30 0 --translate 0.5 0 0 -o "$out/control_edited.ply"
"$d" reconstruct "$out/scan.skin" --control "$out/control_edited.ply" --offset-scale control-size -o "$out/rebuilt_on_edited.ply"
"$d" transform "$out/scan.ply" --scale 1.2 --rotate 0 30 0 --translate 0.5 0 0 -o "$out/scan_moved.ply"
"$d" compare "$out/rebuilt_on_edited.ply" "$out/scan_moved.ply"
# Pictures: the rebuild next to the scan with its heat map (eq. 4.5's error), and a report page.
"$d" preview "$out/rebuilt.ply" --against "$out/scan.ply" --compare --view iso -o "$out/rebuilt_vs_scan.png" --size 1500x600
"$d" report "$out" -o "$out/report.html"
echo "outputs in $out (pictures: rebuilt_vs_scan.png, report.html)"
