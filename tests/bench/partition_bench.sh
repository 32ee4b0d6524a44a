#!/usr/bin/env bash
# Partition benchmark (prints figures; not a test).
#
#   tests/bench/partition_bench.sh [--sizes "1 10 50"] [--ranks "1 2 4"] [--repeat 3] [--no-big-exchange]
#
# For each size (millions of facets, vegetation on) it generates a landscape once, partitions it
# --repeat times at each rank count, and prints the median per-phase seconds, Mfacets/s excluding
# the write, each rank's peak RSS next to the mesh size, and the report's efficiency metric
# (eq. 4.1: T_{i-1} P_{i-1} / (T_i P_i)) between consecutive rank counts. A 50M mesh is skipped
# when memory is short. Last, one exchange of more than 2 GiB between a pair of ranks, verified.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
bin=${MORTAR_BUILD_DIR:-$root/build}/bin
work=${MORTAR_BENCH_DIR:-/tmp/mortar-bench}
sizes="1 10 50"; ranks="1 2 4"; repeat=3; big_exchange=1
while [ $# -gt 0 ]; do
  case "$1" in
    --sizes) sizes=$2; shift 2 ;;
    --ranks) ranks=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --no-big-exchange) big_exchange=0; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
for b in mortar-mesh mortar-partition exchange_bench; do
  [ -x "$bin/$b" ] || { echo "missing $bin/$b: build first (deploy/build.sh)" >&2; exit 1; }
done
if [ "$(id -u)" -eq 0 ]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
mkdir -p "$work"
results=$work/results.jsonl
: > "$results"
mem_kib=$(awk '/MemAvailable/ {print $2}' /proc/meminfo)

echo "host: $(nproc) cores, $((mem_kib / 1024 / 1024)) GiB available; $(mpirun --version | head -1)"
for m in $sizes; do
  # facets = 2 G^2 (1 + vegetation) with vegetation 1.0
  grid=$(/usr/bin/python3 -c "import math; print(round(math.sqrt($m * 1e6 / 4)))")
  # Peak need at np 1 is about 200 bytes a facet; leave headroom for the page cache.
  need_kib=$((m * 1000000 * 200 / 1024))
  if [ "$need_kib" -gt "$mem_kib" ]; then
    echo "== ${m}M facets: skipped (needs ~$((need_kib / 1024)) MiB, $((mem_kib / 1024)) MiB available)"
    continue
  fi
  mesh=$work/land-${m}M.mesh
  if [ ! -f "$mesh" ]; then
    "$bin/mortar-mesh" generate -o "$mesh" --grid "$grid" --vegetation 1.0 \
      --origin 500000,4500000,100 --seed 7 >/dev/null
  fi
  for np in $ranks; do
    for i in $(seq "$repeat"); do
      out=$work/chunks-${m}M-np$np
      rm -rf "$out"
      mpirun -np "$np" --oversubscribe --bind-to none "$bin/mortar-partition" --mesh "$mesh" \
        --out "$out" --min-facets-per-chunk 100000 --quiet --no-progress
      /usr/bin/python3 -c "
import json, os, sys
m = json.load(open('$out/manifest.json'))
print(json.dumps({'size': $m, 'np': $np, 'rep': $i, 'mesh_bytes': os.path.getsize('$mesh'),
                  'facets': m['mesh']['facet_count'], 't': m['timings_s'],
                  'rss': m['peak_rss_bytes_per_rank'], 'rounds': m['exchange_rounds']}))" >> "$results"
    done
  done
  rm -rf "$work"/chunks-${m}M-np*
done

/usr/bin/python3 - "$results" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def med(xs): return statistics.median(xs)
by = {}
for r in rows: by.setdefault((r['size'], r['np']), []).append(r)
phases = ['load', 'morton', 'assign', 'exchange', 'remap', 'write', 'total']
print()
print(f"{'mesh':>6} {'np':>3} " + " ".join(f"{p:>8}" for p in phases) +
      f" {'excl.wr':>8} {'Mfac/s':>7} {'eff':>5} {'peak RSS/rank MiB':>22} {'mesh MiB':>8}")
for size in sorted({k[0] for k in by}):
    prev = None
    for np_ in sorted(k[1] for k in by if k[0] == size):
        rs = by[(size, np_)]
        t = {p: med([r['t'][p] for r in rs]) for p in phases}
        excl = med([r['t']['total'] - r['t']['write'] for r in rs])
        rate = rs[0]['facets'] / excl / 1e6
        rss = [med([r['rss'][k] for r in rs]) / 2**20 for k in range(np_)]
        eff = (prev[0] * prev[1]) / (excl * np_) if prev else float('nan')
        print(f"{str(size)+'M':>6} {np_:>3} " + " ".join(f"{t[p]:8.3f}" for p in phases) +
              f" {excl:8.3f} {rate:7.2f} {eff:5.2f} {','.join(f'{x:.0f}' for x in rss):>22}"
              f" {rs[0]['mesh_bytes']/2**20:8.0f}")
        prev = (excl, np_)
    one = by.get((size, 1)); four = by.get((size, 4))
    if one and four:
        p1 = med([r['rss'][0] for r in one]) / 2**20
        p4 = max(med([r['rss'][k] for r in four]) for k in range(4)) / 2**20
        bound = 1.5 * p1 / 4 + 100
        print(f"       RSS check {size}M: max rank at np4 {p4:.0f} MiB vs 1.5 x {p1:.0f}/4 + 100 = "
              f"{bound:.0f} MiB -> {'ok' if p4 <= bound else 'OVER'}")
print("\nmedians of", max(len(v) for v in by.values()), "runs; 'excl.wr' = total minus write; "
      "eff = eq. 4.1 on excl.wr against the previous rank count")
PY

if [ "$big_exchange" = 1 ]; then
  echo
  mpirun -np 2 --bind-to none "$bin/exchange_bench" 2.25
fi
