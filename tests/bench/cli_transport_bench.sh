#!/usr/bin/env bash
# Benchmark, not a test: the transport floor through mortar-query (client -> gRPC -> a test
# server that traces nothing -> back, the files read and written) against the in-process client
# on the same rays (client_floor_bench: rays already in memory, answers left there), per hit-field
# set and ray file: .rays version 1 (f32 on the wire) and version 2 (f64). The runs are
# interleaved (in-process, mortar-query, and --ab's other mortar-query, in turn) and each figure is
# the median of --repeat; the CLI's share is the median of the runs' (cli / in-process - 1). The
# file I/O floor is dd reading the rays file and writing a new file of the hits' size in the same
# directory; write_fsync is that write made durable (conv=fsync), as mortar-query makes its output
# before renaming it into place. --dir picks where the files live (a disk directory, or /dev/shm for tmpfs).
#   tests/bench/cli_transport_bench.sh [--build build] [--rays 1000000] [--repeat 5]
#       [--dir DIR] [--ab OTHER_MORTAR_QUERY] [--fields "all t,facet facet"] [--files "v1 v2"]
set -euo pipefail
build=build rays=1000000 repeat=5 dir="" ab="" field_sets="all t,facet facet" files="v1 v2"
while [ $# -gt 0 ]; do
  case $1 in
    --build) build=$2; shift 2 ;;
    --rays) rays=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --dir) dir=$2; shift 2 ;;
    --ab) ab=$2; shift 2 ;;
    --fields) field_sets=$2; shift 2 ;;
    --files) files=$2; shift 2 ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
bin=$build/bin
for b in fake_ray_server mortar-query client_floor_bench; do
  [ -x "$bin/$b" ] || { echo "missing $bin/$b: build it first" >&2; exit 1; }
done
work=$(mktemp -d ${dir:+-p "$dir"})
server=""
trap '[ -n "$server" ] && kill $server 2>/dev/null; rm -rf "$work"' EXIT
# Camera-like rays at UTM: one origin, unit directions; version 1 holds them in f32, version 2 in
# f64 (the same directions before their rounding).
/usr/bin/python3 - "$work" "$rays" <<'PY'
import sys
import numpy as np
work, n = sys.argv[1], int(sys.argv[2])
rng = np.random.default_rng(5)
d = rng.normal(size=(n, 3))
d[:, 2] = -np.abs(d[:, 2]) - 1
d /= np.linalg.norm(d, axis=1)[:, None]
o = np.tile([512000.25, 4501000.5, 2180.0], (n, 1))
v1 = np.zeros(n, [("o", "<f8", 3), ("d", "<f4", 3), ("tn", "<f4"), ("tf", "<f4"), ("r", "<u4")])
v1["o"], v1["d"], v1["tf"] = o, d, np.inf
v2 = np.zeros(n, [("o", "<f8", 3), ("d", "<f8", 3), ("tn", "<f8"), ("tf", "<f8")])
v2["o"], v2["d"], v2["tf"] = o, d, np.inf
for name, rec, version in (("v1", v1, 1), ("v2", v2, 2)):
    with open(f"{work}/{name}.rays", "wb") as f:
        f.write(b"MORTRAYS" + np.array([version, 0], "<u4").tobytes())
        f.write(np.array([n], "<u8").tobytes() + rec.tobytes())
PY
"$bin/fake_ray_server" $((1 << 24)) > "$work/port" &
server=$!
for _ in $(seq 50); do grep -q port "$work/port" 2>/dev/null && break; sleep 0.1; done
target=127.0.0.1:$(awk '{print $2}' "$work/port")

median() { sort -g | awk '{a[NR] = $1} END {print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }
now() { date +%s.%N; }
run_cli() {  # wall seconds of one mortar-query run: BINARY OUT ARGS... (to a new output file)
  local q=$1 out=$2; shift 2
  local t0 t1
  rm -f "$work/$out"
  sync -f "$work" 2>/dev/null || true  # the last run's dirty pages are not this run's to write
  t0=$(now)
  "$q" --server "$target" --no-progress intersect "$@" --out "$work/$out" >/dev/null
  t1=$(now)
  echo "$t1 - $t0" | bc -l
}

echo "host: $(nproc) cores; $(uptime); files in $work ($(df --output=fstype "$work" | tail -1))"
printf '%-4s %-9s %-4s %9s %9s %9s %9s %8s %8s' file fields out in-proc_s cli_s cli_Mrays cli_share \
  io_floor write_fsync
[ -n "$ab" ] && printf ' %9s %8s' ab_cli_s ab_share
echo
for file in $files; do
  for fields in $field_sets; do
    if [ "$fields" = all ]; then out=hits.hits; args=(); else out=hits.csv; args=(--fields "$fields"); fi
    read -r -a words <<< "$( [ "$fields" = all ] || echo "${fields//,/ }")"
    inproc=() cli=() other=() share=() other_share=()
    "$bin/mortar-query" --server "$target" --no-progress intersect --rays "$work/$file.rays" \
      "${args[@]}" --out "$work/$out" >/dev/null  # warm-up
    for _ in $(seq "$repeat"); do
      i=$("$bin/client_floor_bench" "$target" "$work/$file.rays" 1 "${words[@]}" | awk '{print $1}')
      c=$(run_cli "$bin/mortar-query" "$out" --rays "$work/$file.rays" "${args[@]}")
      inproc+=("$i") cli+=("$c") share+=("$(echo "100 * ($c / $i - 1)" | bc -l)")
      if [ -n "$ab" ]; then
        a=$(run_cli "$ab" "$out" --rays "$work/$file.rays" "${args[@]}")
        other+=("$a") other_share+=("$(echo "100 * ($a / $i - 1)" | bc -l)")
      fi
    done
    bytes=$(stat -c %s "$work/$out")
    floor=() synced=()
    for _ in $(seq "$repeat"); do
      rm -f "$work/floor.bin"
      sync -f "$work" 2>/dev/null || true
      t0=$(now)
      dd if="$work/$file.rays" of=/dev/null bs=1M status=none
      dd if=/dev/zero of="$work/floor.bin" bs=1M count=$(( (bytes + (1 << 20) - 1) >> 20 )) status=none
      t1=$(now)
      floor+=("$(echo "$t1 - $t0" | bc -l)")
      # mortar-query makes its output durable (fsync before the rename): the same write with
      # conv=fsync is that floor.
      rm -f "$work/floor.bin"
      sync -f "$work" 2>/dev/null || true
      t0=$(now)
      dd if=/dev/zero of="$work/floor.bin" bs=1M count=$(( (bytes + (1 << 20) - 1) >> 20 )) \
        conv=fsync status=none
      t1=$(now)
      synced+=("$(echo "$t1 - $t0" | bc -l)")
    done
    rm -f "$work/floor.bin"
    i=$(printf '%s\n' "${inproc[@]}" | median)
    c=$(printf '%s\n' "${cli[@]}" | median)
    printf '%-4s %-9s %-4s %9.3f %9.3f %9.2f %8.0f%% %9.3f %8.3f' "$file" "$fields" "${out##*.}" \
      "$i" "$c" "$(echo "$rays / $c / 1000000" | bc -l)" "$(printf '%s\n' "${share[@]}" | median)" \
      "$(printf '%s\n' "${floor[@]}" | median)" "$(printf '%s\n' "${synced[@]}" | median)"
    if [ -n "$ab" ]; then
      printf ' %9.3f %7.0f%%' "$(printf '%s\n' "${other[@]}" | median)" \
        "$(printf '%s\n' "${other_share[@]}" | median)"
    fi
    echo
  done
done
# What every invocation pays before its first ray: process start, channel, GetSceneInfo.
startup=()
for _ in $(seq "$repeat"); do
  t0=$(now)
  "$bin/mortar-query" --server "$target" info >/dev/null
  t1=$(now)
  startup+=("$(echo "$t1 - $t0" | bc -l)")
done
printf 'mortar-query start-up (info: process, channel, GetSceneInfo): %.3f s\n' \
  "$(printf '%s\n' "${startup[@]}" | median)"
echo "end: $(uptime)"
