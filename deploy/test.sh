#!/usr/bin/env bash
# Installs what is missing, builds Mortar warning-free (Release, -Werror) and runs every test
# through CTest.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/deploy/install-deps.sh" --tests
bash "$root/deploy/build.sh" -DMORTAR_WERROR=ON -DMORTAR_BUILD_TESTS=ON
cd "${MORTAR_BUILD_DIR:-$root/build}"
ctest --output-on-failure -j "$(nproc)" --timeout 900
