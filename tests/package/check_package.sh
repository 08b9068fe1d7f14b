#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The package as a user takes it (issue 10): `cmake --install` of this build into a fresh prefix,
# then tests/package/consumer configured and built against it by find_package, and again by
# add_subdirectory of the source tree; each consumer runs on a LUT the installed CLI bakes. The
# format and render layers must not pull in OpenCL or FFTW.
# Usage: check_package.sh SOURCE_DIR BUILD_DIR WORK_DIR
set -euo pipefail
src=$1 build=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
cmake --install "$build" --prefix "$work/install" >"$work/install.log"
for f in bin/sparkle include/sparkle/lut.hpp include/sparkle/baker.hpp include/sparkle/render.hpp \
         include/sparkle/image.hpp include/sparkle/version.hpp lib/pkgconfig/sparkle-render.pc \
         include/sparkle/kernels/sparkle_model.h lib/cmake/sparkle/sparkleConfig.cmake \
         lib/pkgconfig/sparkle-format.pc lib/pkgconfig/sparkle-baker.pc share/sparkle/shaders/sparkle_lut.glsl \
         share/doc/sparkle/LICENSE; do
  [[ -e $work/install/$f ]] || { echo "not installed: $f" >&2; exit 1; }
done
ls "$work"/install/lib/libsparkle_format.a "$work"/install/lib/libsparkle_format.so \
   "$work"/install/lib/libsparkle_baker.a "$work"/install/lib/libsparkle_baker.so \
   "$work"/install/lib/libsparkle_render.a "$work"/install/lib/libsparkle_render.so >/dev/null
"$work/install/bin/sparkle" --version | grep -q "$(sed -n 's/^project(sparkle VERSION \([0-9.]*\).*/\1/p' "$src/CMakeLists.txt")"
"$work/install/bin/sparkle" bake -q --occlusion independent --theta-h-res 8 --theta-d-res 4 --phi-d-res 2 \
  --levels 2 -o "$work/lut.exr"
# The build's own compiler and linker flags (a sanitizer build's libraries need the sanitizer's
# runtime in the consumers too).
cxx_flags=$(sed -n 's/^CMAKE_CXX_FLAGS:STRING=//p' "$build/CMakeCache.txt")
link_flags=$(sed -n 's/^CMAKE_EXE_LINKER_FLAGS:STRING=//p' "$build/CMakeCache.txt")
for how in find_package add_subdirectory; do
  if [[ $how = find_package ]]; then
    args=(-DCMAKE_PREFIX_PATH="$work/install")
  else
    args=(-DSPARKLE_SOURCE_DIR="$src")
  fi
  cmake -S "$src/tests/package/consumer" -B "$work/$how" -DCMAKE_BUILD_TYPE=Release "${args[@]}" \
    "-DCMAKE_CXX_FLAGS=$cxx_flags" "-DCMAKE_EXE_LINKER_FLAGS=$link_flags" >"$work/$how.log"
  cmake --build "$work/$how" -j 2 >>"$work/$how.log"
  "$work/$how/read_lut" "$work/lut.exr"
  "$work/$how/prepare"
  "$work/$how/render_panel" "$work/lut.exr" "$work/$how/panel"
  [[ -s $work/$how/panel.exr && -s $work/$how/panel.png ]] || { echo "$how: render_panel wrote no images" >&2; exit 1; }
  for exe in read_lut render_panel; do
    if ldd "$work/$how/$exe" | grep -E 'OpenCL|fftw'; then
      echo "$how: $exe (sparkle::format, sparkle::render) links OpenCL or FFTW" >&2
      exit 1
    fi
  done
done
echo "package: installed, found and added as a subdirectory"
