#!/usr/bin/env bash
# The AddressSanitizer + UndefinedBehaviorSanitizer build (clang, into build-asan/ or
# $MORTAR_SANITIZE_BUILD_DIR) and what runs under it: every test but the MPI ones at np 3 and 4,
# then every fuzz harness for MORTAR_FUZZ_SECONDS seconds (default 20). Any report fails the run.
# docs/operations.md, Sanitizers and fuzzing, says what it costs and when to run it.
#
#   bash deploy/sanitize.sh                  # build, tests, 20 s of each fuzz harness
#   MORTAR_FUZZ_SECONDS=600 bash deploy/sanitize.sh
#   bash deploy/sanitize.sh --fuzz-only      # the fuzz harnesses alone (tests/fuzz/run.sh)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MORTAR_SANITIZE_BUILD_DIR:-$root/build-asan}
seconds=${MORTAR_FUZZ_SECONDS:-20}

bash "$root/deploy/install-deps.sh" --sanitize
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DMORTAR_SANITIZE=address,undefined \
  -DMORTAR_FUZZ=ON -DMORTAR_FUZZ_SECONDS="$seconds" -DMORTAR_FUZZ_SEED="${MORTAR_FUZZ_SEED:-1}" \
  -DMORTAR_WERROR=ON -DMORTAR_BUILD_TESTS=ON \
  > /dev/null
start=$SECONDS
cmake --build "$build" -j "$(nproc)"
echo "sanitize: built in $((SECONDS - start)) s"

# Any ASan or UBSan report ends the process that hit it. Leak checking is off here because
# Open MPI unloads its components before LeakSanitizer reports, leaving their leaks without a
# module to suppress them by; the fuzz tests, which start no MPI, turn it back on for themselves.
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export OMPI_MCA_pml=ob1
cd "$build"
if [ "${1:-}" != "--fuzz-only" ]; then
  # Without the 3- and 4-rank MPI tests and the 6-rank cluster tests: their code paths run at
  # fewer ranks here, and at every rank count in deploy/test.sh.
  start=$SECONDS
  ctest --output-on-failure -j "$(nproc)" --timeout 1800 -LE fuzz -E '(_np[34]|_h3x2)$'
  echo "sanitize: tests in $((SECONDS - start)) s"
fi
start=$SECONDS
ctest --output-on-failure -L fuzz -R 'fuzz_' --timeout $((seconds + 600))
echo "sanitize: fuzzing ($seconds s a harness) in $((SECONDS - start)) s"
