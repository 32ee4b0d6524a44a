#!/usr/bin/env bash
# From a fresh Debian 12 machine to a partitioned landscape: installs what is missing, builds
# (Release), generates the default landscape if there is none, and partitions it on 2 MPI ranks.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/deploy/install-deps.sh"
bash "$root/deploy/build.sh" -DMORTAR_BUILD_TESTS=OFF
bin=${MORTAR_BUILD_DIR:-$root/build}/bin
data=${MORTAR_DATA_DIR:-$root/data}
mkdir -p "$data"
mesh=$data/default.mesh
if [ ! -f "$mesh" ]; then
  # About 4.8M facets: a 1 km x 1 km fractal terrain at 1 m cells, forest patches, UTM-placed.
  "$bin/mortar-mesh" generate -o "$mesh" --grid 1000 --vegetation 1.4 \
    --origin 500000,4500000,120 --seed 1
fi
if [ "$(id -u)" -eq 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
mpirun -np 2 --oversubscribe --bind-to none "$bin/mortar-partition" \
  --mesh "$mesh" --out "$data/default.chunks" --min-facets-per-chunk 100000 --force
