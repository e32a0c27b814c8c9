#!/usr/bin/env bash
# `make check-kernels`: proves the renderer's kernels are device code.
#  1. every kernel header includes only kernel headers and <cstdint> (no
#     OpenVDB, no STL container, no <cmath>: libm is not on a GPU);
#  2. each kernel header compiles on its own as CUDA device code;
#  3. tests/kernels/entries.cu (one thread per pixel calling shade_pixel ->
#     march_ray; one per frustum column calling sweep_column; one per box
#     voxel calling optical_depth_toward) compiles to build/kernels.ptx, which
#     must define its entries and call nothing it does not define (an
#     `.extern .func` would be a libm or libdevice call).
# With Debian's clang-19 in CUDA mode, no CUDA toolkit and no GPU:
#   -x cuda --cuda-device-only -nocudainc -nocudalib --cuda-gpu-arch=sm_90
set -euo pipefail
cd "$(dirname "$0")/.."
CLANG=${CLANG:-clang++-19}
FLAGS=(-x cuda --cuda-device-only -nocudainc -nocudalib --cuda-gpu-arch=sm_90 -std=c++17 -O2
       -Wall -Werror -Iinclude -include cumulo/hostdev.h)
KERNELS=(include/cumulo/hostdev.h include/cumulo/math.h include/cumulo/light/kinds.h
         include/cumulo/render/camera.h include/cumulo/render/kernels/*.h)

bad=0
for h in "${KERNELS[@]}"; do
  while read -r inc; do
    case "$inc" in
      '<cstdint>'|'"cumulo/hostdev.h"'|'"cumulo/math.h"'|'"cumulo/light/kinds.h"'|'"cumulo/render/camera.h"'|'"cumulo/render/kernels/'*'.h"') ;;
      *) echo "check-kernels: $h includes $inc (not a kernel header)"; bad=1 ;;
    esac
  done < <(sed -n 's/^#include[[:space:]]*\(.*\)$/\1/p' "$h")
done
[ $bad -eq 0 ] || exit 1

for h in "${KERNELS[@]}"; do
  echo "#include \"${h#include/}\"" | "$CLANG" "${FLAGS[@]}" -fsyntax-only -
done
echo "check-kernels: ${#KERNELS[@]} kernel headers compile as device code on their own"

mkdir -p build
"$CLANG" "${FLAGS[@]}" -S tests/kernels/entries.cu -o build/kernels.ptx
if grep -n '\.extern' build/kernels.ptx; then
  echo "check-kernels: build/kernels.ptx calls functions it does not define (above)"; exit 1
fi
entries=$(grep -c '^\.visible \.entry' build/kernels.ptx || true)
for e in cumulo_shade_frame cumulo_shade_frame_deep cumulo_sweep_frustum cumulo_box_depths cumulo_walk_photons; do
  grep -q "^\.visible \.entry $e(" build/kernels.ptx || { echo "check-kernels: no entry $e"; exit 1; }
done
echo "check-kernels: build/kernels.ptx ($(wc -l < build/kernels.ptx) lines, sm_90), $entries entries:"
grep '^\.visible \.entry' build/kernels.ptx | sed 's/^/  /'
