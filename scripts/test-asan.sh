#!/usr/bin/env bash
# `make test-asan [ASAN_PYTEST="pytest arguments"]`: the core, the Python
# modules and the C++ tests built with clang-19's AddressSanitizer +
# UndefinedBehaviorSanitizer (fuzz/CMakeLists.txt, in build/fuzz: the same
# objects as the fuzz targets, so `make fuzz` after it builds only the
# targets), then the C++ tests with the leak check and pytest against the
# sanitized modules. pytest runs the venv's Python with clang's ASan runtime
# preloaded (the interpreter is not built with it, and the runtime must come
# first; it holds UBSan's too) and imports cumulo from build/fuzz/python:
# python/cumulo with the sanitized modules. Every process the tests start
# inherits both (`python -m cumulo`, farm workers), so the CLI runs
# sanitized too. Any report fails the run (a child's too). Arguments (or ASAN_PYTEST) go to
# pytest: `scripts/test-asan.sh tests/python/test_io.py -k vdb`; CI passes
# a selection (.ci/run), the whole of pytest takes about 15 min here.
set -euo pipefail
cd "$(dirname "$0")/.."
B=build/fuzz
PY=$PWD/.venv/bin/python

cmake -S fuzz -B "$B" -G Ninja -DCMAKE_CXX_COMPILER=clang++-19 -DCUMULO_FUZZ_PYTHON=ON \
  -DPython_EXECUTABLE="$PY" >/dev/null
cmake --build "$B" -j2 >/dev/null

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
mkdir -p "$B/work"
tests_log="$B/work/asan_tests.log"
cpp=0
py=0
ASAN_OPTIONS=detect_leaks=1:halt_on_error=1:strict_string_checks=1 \
  "$B/cumulo_asan_tests" >"$tests_log" 2>&1 || cpp=$?
if [ $cpp -ne 0 ]; then
  tail -30 "$tests_log"
  echo "make test-asan: C++ tests failed under ASan + UBSan (see $tests_log)"
fi
passed=$(grep -o 'PASSED  \] [0-9]*' "$tests_log" | grep -o '[0-9]*$' || true)
skipped=$(grep -o 'SKIPPED \] [0-9]* test' "$tests_log" | grep -o '[0-9]*' | head -1 || true)
echo "C++ tests under ASan + UBSan: ${passed:-0} passed, ${skipped:-0} skipped"

# CUMULO_SANITIZED tells the tests that cannot run under ASan (an address
# space limit: ASan reserves terabytes of shadow memory) to use ASan's
# allocation cap instead.
# Reports go to files (log_path, one per process): a test that expects a
# child to fail (bad input: exit 2) would otherwise pass on a child that
# failed with a report. Any file there fails the run.
ASAN_RUNTIME=$(clang++-19 -print-file-name=libclang_rt.asan-x86_64.so)
reports=$PWD/$B/work/sanitizer-report
rm -f "$reports".*
# shellcheck disable=SC2086  # ASAN_PYTEST is a list of arguments
CUMULO_SANITIZED=1 ASAN_OPTIONS=detect_leaks=0:halt_on_error=1:log_path=$reports \
  UBSAN_OPTIONS=$UBSAN_OPTIONS:log_path=$reports LD_PRELOAD="$ASAN_RUNTIME" \
  PYTHONPATH="$PWD/$PKG" "$PY" -m pytest -p no:cacheprovider ${ASAN_PYTEST:-} "$@" || py=$?
if compgen -G "$reports.*" >/dev/null; then
  for f in "$reports".*; do echo "== $f"; head -40 "$f"; done
  echo "make test-asan: sanitizer reports in pytest's processes (above)"
  py=1
fi
if [ $cpp -ne 0 ] || [ $py -ne 0 ]; then
  echo "make test-asan: FAILED (C++ tests exit $cpp, pytest exit $py)"
  exit 1
fi
echo "make test-asan: clean (ASan + UBSan: the C++ tests and pytest, no report)"
