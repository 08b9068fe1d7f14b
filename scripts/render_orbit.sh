#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The orbit animation of docs/rendering.md: the default paint in sun, the gallery's cylinder, the
# camera on an orbit about the vertical through its centre at 1.5 m, −30° to 30° in 1° steps
# (61 frames, 480 × 270, one display scale: the middle frame's), through `sparkle render`, then
# assembled with ffmpeg (H.264, 12 frames a second) into docs/images/orbit.mp4. With `truth`, the
# LUT beside the explicit-flake ground truth instead (`--backend flakes`: the same fixed paint in
# every frame), −10° to 10° in ½° steps (41 frames, LUT left, truth right, one display scale) into
# docs/images/orbit-truth.mp4 (a few minutes). Needs ffmpeg: scripts/install-deps.sh gallery.
# Usage: scripts/render_orbit.sh [BUILD] [truth] (default build).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BUILD=${1:-build}
MODE=${2:-lut}
[[ $MODE = lut || $MODE = truth ]] || { echo "render_orbit.sh: the mode is 'lut' or 'truth', not '$MODE'" >&2; exit 2; }
[[ $BUILD = /* ]] || BUILD=$ROOT/$BUILD
SPARKLE=$BUILD/sparkle
command -v ffmpeg >/dev/null || { echo "render_orbit.sh: ffmpeg is missing: scripts/install-deps.sh gallery" >&2; exit 2; }
TMP=$(mktemp -d "${TMPDIR:-/tmp}/sparkle-orbit.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
export POCL_CACHE_DIR=${POCL_CACHE_DIR:-$BUILD/pocl-cache}
"$SPARKLE" bake -q -o "$TMP/sun.exr"
common=(--object cylinder --object-size 0.3 --object-length 1.2 --fov 40 --width 480 --height 270
        --sun-elevation 30 --sun-azimuth -70 --camera-target 0 0 0.3)
# The camera at azimuth a from the gallery's direction (0, −1, 0.2)/|·|, 1.5 m from the target.
position() { awk -v a="$1" 'BEGIN { n = sqrt(1.04); r = atan2(0, -1) / 180 * a; d = 1.5
  printf "%.5f %.5f %.5f\n", d / n * sin(r), -d / n * cos(r), 0.3 + d * 0.2 / n }'; }
read -r x y z < <(position 0)
scale=$("$SPARKLE" render "$TMP/sun.exr" --json "${common[@]}" --camera-position "$x" "$y" "$z" \
  -o "$TMP/middle.exr" --png none 2>/dev/null | sed -n 's/.*"display_scale": *\([0-9.eE+-]*\).*/\1/p')
if [[ $MODE = lut ]]; then
  for f in $(seq 0 60); do
    read -r x y z < <(position $((f - 30)))
    "$SPARKLE" render "$TMP/sun.exr" -q "${common[@]}" --camera-position "$x" "$y" "$z" --display-scale "$scale" \
      -o "$TMP/frame.exr" --png "$(printf '%s/frame-%03d.png' "$TMP" "$f")"
  done
  ffmpeg -loglevel error -y -framerate 12 -i "$TMP/frame-%03d.png" -c:v libx264 -pix_fmt yuv420p -crf 20 \
    "$ROOT/docs/images/orbit.mp4"
  echo "written: docs/images/orbit.mp4 (61 frames, display scale $scale)"
  exit 0
fi
for f in $(seq 0 40); do
  read -r x y z < <(position "$(awk -v f="$f" 'BEGIN { printf "%.1f", (f - 20) / 2 }')")
  for backend in consumer flakes; do
    "$SPARKLE" render "$TMP/sun.exr" -q "${common[@]}" --camera-position "$x" "$y" "$z" --display-scale "$scale" \
      --backend "$backend" -o "$TMP/frame.exr" --png "$(printf '%s/%s-%03d.png' "$TMP" "$backend" "$f")"
  done
done
ffmpeg -loglevel error -y -framerate 12 -i "$TMP/consumer-%03d.png" -framerate 12 -i "$TMP/flakes-%03d.png" \
  -filter_complex hstack=inputs=2 -c:v libx264 -pix_fmt yuv420p -crf 20 "$ROOT/docs/images/orbit-truth.mp4"
echo "written: docs/images/orbit-truth.mp4 (41 frames, LUT left, explicit flakes right, display scale $scale)"
