#!/usr/bin/env bash
# `make test-asan`: the core, the Python modules and the C++ tests built with
# AddressSanitizer + UndefinedBehaviorSanitizer (CMake option CUMULO_SANITIZE,
# in build/asan), then ctest and pytest against that build. pytest runs the
# venv's Python with GCC's ASan runtime preloaded (the interpreter is not
# built with it, and the runtime must come first) and imports cumulo from
# build/asan/python: python/cumulo with the sanitized modules. Every process
# the tests start inherits both (`python -m cumulo`, farm workers), so the
# CLI runs sanitized too. Any report fails the run. Extra arguments go to
# pytest (e.g. `scripts/test-asan.sh -k vdb`).
set -euo pipefail
cd "$(dirname "$0")/.."
B=build/asan
PY=$PWD/.venv/bin/python

cmake -S . -B "$B" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCUMULO_SANITIZE=ON -DCUMULO_BUILD_TESTS=ON \
  -DCUMULO_BUILD_PYTHON=ON -DPython_EXECUTABLE="$PY" >/dev/null
cmake --build "$B" -j2

PKG=$B/python
rm -rf "$PKG"
mkdir -p "$PKG"
cp -r python/cumulo "$PKG/"
cp "$B"/_core*.so "$B"/_imageio*.so "$PKG/cumulo/"

# halt_on_error: the first report ends the process with a failure. Leaks are
# checked in the C++ tests (fuzz/lsan.supp: OpenVDB's, upstream) but not in
# Python, whose interpreter keeps its objects at exit by design.
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export LSAN_OPTIONS=suppressions=$PWD/fuzz/lsan.supp:print_suppressions=0
cpp=0
py=0
ASAN_OPTIONS=detect_leaks=1:halt_on_error=1:strict_string_checks=1 \
  ctest --test-dir "$B" --output-on-failure -j2 || cpp=$?
# CUMULO_SANITIZED tells the tests that cannot run under ASan (an address
# space limit: ASan reserves terabytes of shadow memory) to skip.
CUMULO_SANITIZED=1 ASAN_OPTIONS=detect_leaks=0:halt_on_error=1 \
  LD_PRELOAD="$(gcc -print-file-name=libasan.so):$(gcc -print-file-name=libubsan.so)" \
  PYTHONPATH="$PWD/$PKG" "$PY" -m pytest -p no:cacheprovider "$@" || py=$?
if [ $cpp -ne 0 ] || [ $py -ne 0 ]; then
  echo "make test-asan: FAILED (ctest exit $cpp, pytest exit $py)"
  exit 1
fi
echo "make test-asan: clean (ASan + UBSan: ctest and pytest)"
