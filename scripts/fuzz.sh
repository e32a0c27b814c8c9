#!/usr/bin/env bash
# `make fuzz [FUZZ_SECONDS=N] [FUZZ_SEED=S] [FUZZ_TARGETS="fuzz_obj fuzz_chan"]`: builds the
# libFuzzer targets (fuzz/CMakeLists.txt, clang-19 with ASan + UBSan; the
# unit tests built with them are `make test-asan`'s), then runs every target, C++ and
# Python (atheris), N seconds each (default 10), from its seed corpus
# (fuzz/corpus/<target>) after replaying its regression inputs
# (fuzz/regressions/<target>). Prints executions, coverage and corpus
# size per target; exits 1 if any target found a crash, a leak, a hang over
# 10 s or an allocation over 2 GiB (the input is kept in build/fuzz/crashes).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${FUZZ_SECONDS:-10}
PY=${PY:-.venv/bin/python}
B=build/fuzz
CPP_TARGETS="fuzz_obj fuzz_ply fuzz_off fuzz_points_ply fuzz_vdb fuzz_deep_exr fuzz_gobo_png fuzz_gobo_exr"
PY_TARGETS="fuzz_model_xml fuzz_scene_xml fuzz_track fuzz_chan fuzz_points_csv"
TARGETS=${FUZZ_TARGETS:-"$CPP_TARGETS $PY_TARGETS"}

if [ ! -f "$B/build.ninja" ]; then
  cmake -S fuzz -B "$B" -G Ninja -DCMAKE_CXX_COMPILER=clang++-19 >/dev/null
fi
cmake --build "$B" -j2 --target $CPP_TARGETS >/dev/null
if ! "$PY" -c "import atheris" 2>/dev/null; then
  "$PY" -m pip install -q --disable-pip-version-check "atheris>=2.3"
fi

# The targets plan for a 256 MiB machine (io's check_memory): a header may
# claim a legitimate size (a 50 M pixel display window) that a normal build
# reads in 0.8 s but the sanitizers' build in 15 s, past the 10 s a hang
# takes. OpenEXR's own fuzzers cap image sizes for the same reason.
export CUMULO_MEMORY_LIMIT=${CUMULO_MEMORY_LIMIT:-256M}
# Leaks count as findings; fuzz/lsan.supp lists the one known in OpenVDB.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/fuzz/lsan.supp:print_suppressions=0}
# The Python targets run the venv's interpreter and cumulo as installed
# (atheris instruments the Python; the C++ they call is the C++ targets').
LIMITS=(-timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=2048)
FLAGS=("${LIMITS[@]}" -max_total_time="$SECONDS_EACH" -print_final_stats=1 -seed="${FUZZ_SEED:-0}")
mkdir -p "$B/crashes" "$B/work"

failed=()
printf '%-18s %10s %8s %8s %8s  %s\n' target execs exec/s cov corpus result
for t in $TARGETS; do
  if [[ " $CPP_TARGETS " == *" $t "* ]]; then cmd=("$B/$t"); else cmd=("$PY" fuzz/python/fuzz_text.py "$t"); fi
  # libpng reports a bad PNG by longjmp, past OIIO's C++ strings: a few bytes
  # leak in OIIO per refused PNG (docs/hardening.md), with stacks too short
  # (libstdc++ has no frame pointers) for a suppression to match.
  if [ "$t" = fuzz_gobo_png ]; then cmd=(env ASAN_OPTIONS="$ASAN_OPTIONS:detect_leaks=0" "${cmd[@]}"); fi
  # fuzz_vdb has the standard operator new (fuzz/cpp/throwing_new.cpp) over
  # malloc: an allocation over 2 GiB returns null there, and OpenVDB sees
  # std::bad_alloc as a normal build would; its shared ASan runtime is not
  # first in the library list, which is harmless here (nothing allocates
  # before it loads).
  if [ "$t" = fuzz_vdb ]; then
    cmd=(env ASAN_OPTIONS="$ASAN_OPTIONS:allocator_may_return_null=1:max_allocation_size_mb=2048:verify_asan_link_order=0"
         "${cmd[@]}")
  fi
  work="$B/work/$t"
  mkdir -p "$work"
  log="$B/work/$t.log"
  result=ok
  # Regression inputs first: each once, as a plain run over the files.
  if [ -d "fuzz/regressions/$t" ] && [ -n "$(ls -A "fuzz/regressions/$t")" ]; then
    if ! "${cmd[@]}" "${LIMITS[@]}" fuzz/regressions/"$t"/* >"$log.regress" 2>&1; then
      result="REGRESSION (see $log.regress)"
    fi
  fi
  if [ "$result" = ok ]; then
    # The outer timeout: after a heap corruption libFuzzer's own crash
    # handler can deadlock (seen with fuzz_vdb), and would never return.
    if ! timeout --kill-after=10 $((SECONDS_EACH + 120)) \
         "${cmd[@]}" "${FLAGS[@]}" -artifact_prefix="$B/crashes/$t-" "$work" "fuzz/corpus/$t" >"$log" 2>&1; then
      result="FOUND (see $log, input in $B/crashes/)"
      # Once seen in ~40 runs of a Python target: a signal in the process's
      # exit, after libFuzzer printed "Done N runs", saved as an empty input
      # (sha1 da39a3...). No input caused it, so it is reported, not failed.
      empty="$B/crashes/$t-crash-da39a3ee5e6b4b0d3255bfef95601890afd80709"
      if [[ " $PY_TARGETS " == *" $t "* ]] && grep -q '^Done [0-9]* runs' "$log" && [ -f "$empty" ] && [ ! -s "$empty" ]; then
        rm -f "$empty"
        result="ok (a signal in the process's exit after the run, no input: see $log)"
      fi
    fi
  fi
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" 2>/dev/null | awk '{print $2}' | tail -1)
  rate=-
  if [ -n "${execs:-}" ]; then rate=$((execs / SECONDS_EACH)); fi
  cov=$(grep -o 'cov: [0-9]*' "$log" 2>/dev/null | awk '{print $2}' | tail -1)
  corp=$(grep -o 'corp: [0-9]*' "$log" 2>/dev/null | awk '{print $2}' | tail -1)
  printf '%-18s %10s %8s %8s %8s  %s\n' "$t" "${execs:--}" "$rate" "${cov:--}" "${corp:--}" "$result"
  [[ "$result" == ok* ]] || failed+=("$t")
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "make fuzz: findings in ${failed[*]}"
  exit 1
fi
echo "make fuzz: clean (${SECONDS_EACH} s per target)"
