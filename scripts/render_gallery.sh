#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The pictures of docs/rendering.md: the default paint baked for the sun and for an overcast sky
# (examples/light-overcast.toml), a cylinder lying along x rendered near (1 m), mid (3 m) and far
# (12 m) with the same 40° lens and, per light, the same display scale, each picture and a 3 × 2 contact sheet (oiiotool --mosaic) into
# docs/images/. Usage: scripts/render_gallery.sh [BUILD] (default build; the build must exist).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BUILD=${1:-build}
[[ $BUILD = /* ]] || BUILD=$ROOT/$BUILD
SPARKLE=$BUILD/sparkle
OUT=$ROOT/docs/images
TMP=$(mktemp -d "${TMPDIR:-/tmp}/sparkle-gallery.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
mkdir -p "$OUT"
export POCL_CACHE_DIR=${POCL_CACHE_DIR:-$BUILD/pocl-cache}

"$SPARKLE" bake -q -o "$TMP/sun.exr"
"$SPARKLE" bake -q --config "$ROOT/examples/light-overcast.toml" -o "$TMP/overcast.exr"

# Distances along the same direction (from (0, -1, 0.2) toward the target), the same lens.
declare -A DISTANCE=([near]=1.0 [mid]=3 [far]=12)
common=(--object cylinder --object-size 0.3 --object-length 1.2 --fov 40 --width 480 --height 270)
for light in sun overcast; do
  if [[ $light = sun ]]; then
    sky=(--sun-elevation 30 --sun-azimuth -70 --sky-radiance 0.02 0.025 0.035)
  else
    # The overcast sky: the LUT's 20° bright disk high in the sky, a dimmer uniform sky around it.
    sky=(--sun-elevation 65 --sun-azimuth -60 --sky-radiance 0.06 0.06 0.065)
  fi
  # One display scale per light, the mid picture's automatic one (its pixels average the sparkles:
  # 0.18 is the flake lobe's median), so that the three distances
  # compare (the mean stays, the sparkles fade).
  scale=0
  for d in mid near far; do
    read -r x y z < <(awk -v d="${DISTANCE[$d]}" 'BEGIN { n = sqrt(1 + 0.04); printf "%.4f %.4f %.4f\n", 0, -d / n, 0.3 + d * 0.2 / n }')
    "$SPARKLE" render "$TMP/$light.exr" --json "${common[@]}" "${sky[@]}" --camera-position "$x" "$y" "$z" \
      --camera-target 0 0 0.3 --display-scale "$scale" -o "$TMP/$light-$d.exr" --png "$OUT/$light-$d.png" \
      >"$TMP/report.json" 2>/dev/null
    [[ $scale != 0 ]] || scale=$(sed -n 's/.*"display_scale": *\([0-9.eE+-]*\).*/\1/p' "$TMP/report.json")
  done
done
oiiotool "$OUT/sun-near.png" "$OUT/sun-mid.png" "$OUT/sun-far.png" \
  "$OUT/overcast-near.png" "$OUT/overcast-mid.png" "$OUT/overcast-far.png" \
  --mosaic:pad=4 3x2 -o "$OUT/contact-sheet.png"
echo "written to ${OUT#$ROOT/}: sun-{near,mid,far}.png, overcast-{near,mid,far}.png, contact-sheet.png"
