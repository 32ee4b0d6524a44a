#!/usr/bin/env bash
# Every fuzz harness for SECONDS seconds each (default 600), in the sanitizer build:
#   bash tests/fuzz/run.sh 600
# New inputs that widen coverage collect in build-asan/fuzz-corpus/<target>/; a crash is saved
# in build-asan/fuzz-artifacts/<target>/: copy it into tests/fuzz/regressions/<target>/ with the
# fix, and every build replays it from then on.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
MORTAR_FUZZ_SEED=${MORTAR_FUZZ_SEED:-0} MORTAR_FUZZ_SECONDS=${1:-600} exec bash "$root/deploy/sanitize.sh" --fuzz-only
