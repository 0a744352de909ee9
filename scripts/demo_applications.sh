#!/usr/bin/env bash
# Chapter 5 on real faces from ../shared/data: aging and rejuvenation by 3D skin transfer between
# the facefuns composites of 18- and 56-year-old women (5.1.1), a skin transfer between two ICT
# identities, a center face of them and a shape exaggeration with the scan rebuilt (5.2), a
# detail exaggeration (5.3); pictures of each and a report page. Outputs go to ./out/applications.
# Usage: scripts/demo_applications.sh
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
data=$(cd "$here/../shared/data" && pwd)
"$here/scripts/setup.sh" >/dev/null
d="$here/build/dermis"
out="$here/out/applications"
mkdir -p "$out"
generic=(--generic "$data/generic/mediapipe_canonical_face.ply" --features "$data/generic/mediapipe_canonical_face.features.csv")
# Hierarchies (feature points derived from the generic model for the composites, given for ICT).
"$d" hierarchy "$data/scans/facefuns_hires_avg_f18.ply" "${generic[@]}" -o "$out/f18" -q
"$d" hierarchy "$data/scans/facefuns_hires_avg_f56.ply" "${generic[@]}" -o "$out/f56" -q
for i in 000 001; do
  "$d" hierarchy "$data/scans/ict_face_identity$i.ply" --landmarks "$data/landmarks/ict_face_identity$i.csv" "${generic[@]}" -o "$out/ict$i" -q
done
# 5.1.1: the 56-year-old's skin on the 18-year-old's low-resolution shape, and the reverse.
"$d" transfer --skin "$out/f56/D_O-L.skin" --onto "$out/f18" -o "$out/f18_with_f56_skin.ply"
"$d" transfer --skin "$out/f18/D_O-L.skin" --onto "$out/f56" -o "$out/f56_with_f18_skin.ply"
# 5.1: one ICT identity's high-resolution skin on another's shape.
"$d" transfer --skin "$out/ict000/D_O-H.skin" --onto "$out/ict001" -o "$out/ict001_with_ict000_skin.ply"
# 5.2: the center of the two ICT faces, identity 000 exaggerated 60 % at low resolution, its scan rebuilt.
"$d" average "$out/ict000" "$out/ict001" -o "$out/ict_center"
"$d" exaggerate "$out/ict000" --center "$out/ict_center" --level low --factor 0.6 -o "$out/ict000_exaggerated"
# 5.3: identity 000's high-low detail exaggerated 90 %.
"$d" exaggerate-detail "$out/ict000" --center "$out/ict_center" --detail H-L --factor 0.9 -o "$out/ict000_detail_exaggerated"
# Pictures: before | after side by side, and the change as a heat map.
p="$out/pictures"
mkdir -p "$p"
"$d" preview "$data/scans/facefuns_hires_avg_f18.ply" "$out/f18_with_f56_skin.ply" "$data/scans/facefuns_hires_avg_f56.ply" --view front --view 30,0 -o "$p/aging_f18_f56skin_f56.png" --size 1800x1200
"$d" preview "$data/scans/facefuns_hires_avg_f56.ply" "$out/f56_with_f18_skin.ply" "$data/scans/facefuns_hires_avg_f18.ply" --view front --view 30,0 -o "$p/rejuvenation_f56_f18skin_f18.png" --size 1800x1200
"$d" preview "$data/scans/ict_face_identity001.ply" "$out/ict001_with_ict000_skin.ply" "$data/scans/ict_face_identity000.ply" --view front --view iso -o "$p/transfer_ict001_ict000skin_ict000.png" --size 1800x1200
"$d" preview "$out/ict000_exaggerated/scan_exaggerated.ply" --against "$data/scans/ict_face_identity000.ply" --compare --view front -o "$p/exaggerated_ict000.png" --size 1800x700
"$d" preview "$out/ict000_detail_exaggerated/high_exaggerated.ply" --against "$out/ict000/high.ply" --compare --view front -o "$p/detail_exaggerated_ict000.png" --size 1800x700
"$d" report "$out" -o "$out/report.html" --images "$p/report"   # every mesh of the folder: the three transfers
# The folders of 5.2 and 5.3 from their manifests: before | after | the change as a heat map.
for f in ict_center ict000_exaggerated ict000_detail_exaggerated; do
  "$d" report "$out/$f" -o "$out/report_$f.html" --images "$p/report_$f" -q
done
echo "outputs in $out (pictures in $p; report.html, report_ict_center.html, report_ict000_exaggerated.html, report_ict000_detail_exaggerated.html)"
