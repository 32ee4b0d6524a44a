#!/usr/bin/env bash
# Ray-throughput benchmark of the service (prints figures; not a test).
#
#   tests/bench/ray_service_bench.sh [--facets 2.5] [--vegetation 0.5] [--ranks "1 2"]
#       [--repeat 3] [--rays 1000000] [--threads N] [--data DIR] [--no-cache] [--profile]
#       [-- any further ray_service_bench option, e.g. --rays-per-message 65536]
#
# Generates a landscape of about --facets million facets with vegetation at UTM coordinates once
# (cached under DIR, default $MORTAR_BUILD_DIR/bench-data), then runs ray_service_bench: two sets
# of --rays rays (pinhole camera 2 km out; cosine hemisphere from the surface) traced by one
# whole-mesh ChunkScene in-process and by mortard at each rank count with cores/np threads a rank,
# the partition cached in DIR between rank counts; then the same client calls against a test
# server that traces nothing (the transport floor, and the ratio it alone allows). Figures taken
# under load are not to be trusted: the load average is printed at the start and the end.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=${MORTAR_BUILD_DIR:-$root/build}
bin=$build/bin
facets=2.5; vegetation=0.5; ranks="1 2"; repeat=3; rays=1000000; threads=0
data=""; cache=1; extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --facets) facets=$2; shift 2 ;;
    --vegetation) vegetation=$2; shift 2 ;;
    --ranks) ranks=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --rays) rays=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --data) data=$2; shift 2 ;;
    --no-cache) cache=0; shift ;;
    --profile) extra+=(--profile); shift ;;
    --) shift; extra+=("$@"); break ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
data=${data:-$build/bench-data}
for b in mortar-mesh mortard ray_service_bench; do
  [ -x "$bin/$b" ] || { echo "missing $bin/$b: build it first (ninja -C $build $b)" >&2; exit 1; }
done
if [ "$(id -u)" -eq 0 ]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
export MORTAR_BIN_DIR=$bin
# The benchmark forks mpiexec while its gRPC client is alive; with gRPC's fork handlers on, the
# client channel of the server started after such a fork often never connected (gRPC 1.51).
export GRPC_ENABLE_FORK_SUPPORT=${GRPC_ENABLE_FORK_SUPPORT:-false}
mkdir -p "$data"

# facets = 2 G^2 (1 + vegetation): the grid that gives about --facets million.
grid=$(/usr/bin/python3 -c "import math; print(round(math.sqrt($facets * 1e6 / (2 * (1 + $vegetation)))))")
mesh=$data/land-g${grid}-v${vegetation}.mesh
if [ ! -f "$mesh" ]; then
  echo "generating $mesh (grid $grid, vegetation $vegetation)"
  "$bin/mortar-mesh" generate -o "$mesh" --grid "$grid" --vegetation "$vegetation" \
    --origin 512000,4501000,180 --seed 7 >/dev/null
fi
cache_args=()
if [ "$cache" = 1 ]; then cache_args=(--cache "$data/chunks-g${grid}-v${vegetation}"); fi

echo "host: $(nproc) cores; $(uptime)"
echo "+ ray_service_bench --mesh $mesh --rays $rays --ranks \"$ranks\" --repeat $repeat ${cache_args[*]} ${extra[*]}"
# shellcheck disable=SC2086  # --ranks is a list of words
"$bin/ray_service_bench" --mesh "$mesh" --work "$data/work" --rays "$rays" --ranks $ranks \
  --repeat "$repeat" --threads "$threads" "${cache_args[@]}" "${extra[@]}"
echo "end: $(uptime)"
