#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Installs the Debian 12 packages the build, the bake and the tests need, if any is missing;
# `install-deps.sh fuzz` also clang with libFuzzer for `make fuzz`, `install-deps.sh lint`
# clang-format and clang-tidy for `make lint`, `install-deps.sh bench` matplotlib for `make bench`'s chart,
# `install-deps.sh gallery` ffmpeg for scripts/render_orbit.sh's animation.
set -euo pipefail
packages=(
  cmake make g++ pkg-config
  pocl-opencl-icd ocl-icd-opencl-dev opencl-headers opencl-clhpp-headers clinfo
  libopenexr-dev libimath-dev openexr openimageio-tools libcli11-dev nlohmann-json3-dev libtomlplusplus-dev libfftw3-dev
  libpng-dev libgtest-dev libbenchmark-dev librandom123-dev
  glslang-tools
  libegl-dev libgl-dev libopengl-dev libegl-mesa0 libgl1-mesa-dri
)
[ "${1:-}" = fuzz ] && packages+=(clang-14 libclang-rt-14-dev)
[ "${1:-}" = lint ] && packages+=(clang-format-14 clang-tidy-14)
[ "${1:-}" = bench ] && packages+=(python3-matplotlib)
[ "${1:-}" = gallery ] && packages+=(ffmpeg)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "installing missing Debian packages: ${missing[*]}"
if [ "$(id -u)" -eq 0 ]; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
elif command -v sudo >/dev/null; then
  sudo apt-get update -qq
  sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "error: missing packages ${missing[*]}; run as root or install them with apt-get" >&2
  exit 1
fi
