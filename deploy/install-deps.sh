#!/usr/bin/env bash
# Installs Mortar's build and test dependencies from Debian 12 packages. Idempotent: it only calls
# apt-get when a package is missing. Run as root or with sudo available. `--tests` adds what only
# the tests need (a one-node Slurm cluster for the batch script's test, other tools' model files,
# iproute2 for the simulated cluster), which deploy/test.sh passes and deploy/quickstart.sh does
# not; `--sanitize` adds clang for deploy/sanitize.sh.
#
# Prints one line per step; apt's own output goes to a log file (its path is printed, and its
# last lines too when a step fails). MORTAR_DEPS_LOG overrides the path.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libopenmpi-dev openmpi-bin
  libembree-dev libtbb-dev librandom123-dev
  python3-matplotlib  # the chart of client/python/lidar_scan.py
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libabsl-dev
  libspdlog-dev libcli11-dev nlohmann-json3-dev libssl-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libpng-dev python3 python3-numpy python3-grpcio python3-protobuf time
  # pip install --no-build-isolation client/python, into a venv (README, Install)
  python3-venv python3-pip python3-setuptools python3-wheel
)
if [ "${1:-}" = "--tests" ] || [ "${1:-}" = "--sanitize" ]; then
  # iproute2: tests/cluster's simulated hosts (network namespaces, veths, a bridge, tbf)
  PACKAGES+=(slurm-wlm munge assimp-testmodels iproute2)
fi
if [ "${1:-}" = "--sanitize" ]; then
  PACKAGES+=(clang libclang-rt-14-dev)  # deploy/sanitize.sh: ASan, UBSan and libFuzzer
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

log=${MORTAR_DEPS_LOG:-${MORTAR_BUILD_DIR:-$root/build}/install-deps.log}
mkdir -p "$(dirname "$log")"
: > "$log"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

# step NAME COMMAND...: one line for the step, its output appended to the log.
step() {
  local name=$1 start=$SECONDS status=0
  shift
  printf 'install-deps: %s ... ' "$name"
  { echo "=== $name: $*"; } >> "$log"
  "$@" >> "$log" 2>&1 || status=$?
  if [ "$status" -ne 0 ]; then
    echo "failed (exit $status)"
    echo "install-deps: the last lines of $log:" >&2
    tail -n 25 "$log" >&2
    exit "$status"
  fi
  echo "done ($((SECONDS - start)) s)"
}

echo "install-deps: ${#missing[@]} of ${#PACKAGES[@]} packages missing; apt's output goes to $log"
step "apt-get update" $SUDO apt-get update -q
step "installing ${missing[*]}" \
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
