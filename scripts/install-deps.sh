#!/usr/bin/env bash
# Installs cumulo's system dependencies (Debian 12 packages) and its Python
# virtual environment. Idempotent: it skips what is present and runs
# `apt-get update` only when a package is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

PKGS=(
  cmake ninja-build g++ pkg-config
  libopenvdb-dev libboost-iostreams-dev libblosc-dev zlib1g-dev
  libtbb-dev libopenexr-dev libimath-dev libopenimageio-dev
  openimageio-tools libopenvdb-tools libgtest-dev
  libllvm19 clang-format-19 clang-19 libclang-rt-19-dev
)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "cumulo: installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The virtual environment is made from the python3 on PATH (not Debian's).
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "cumulo: creating .venv from $(command -v "$PY")"
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi
# Build requirements are installed into the venv so that `pip install
# --no-build-isolation` reuses the CMake build folder between runs.
.venv/bin/python -m pip install -q --disable-pip-version-check \
  "scikit-build-core>=0.10" "nanobind>=2.0" numpy pytest hypothesis tqdm ruff \
  "dask[distributed]>=2023" "Pillow>=9" "openjd-model>=0.4" "PyYAML>=5" "opencue-pyoutline>=1.0" "usd-core>=23.11"
# Validation against an independent renderer (tests/python/test_mitsuba.py);
# its llvm variant uses Debian's libllvm19 above.
.venv/bin/python -m pip install -q --disable-pip-version-check "mitsuba>=3.5"
