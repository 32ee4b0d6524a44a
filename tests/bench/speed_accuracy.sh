#!/usr/bin/env bash
# Speed against accuracy (prints figures; not a test): every tracing mode on every failure scene
# of tests/accuracy, against the f64 reference, then the chart.
#
#   tests/bench/speed_accuracy.sh [--size bench|test] [--repeats 3] [--out docs]
#       [-- any further speed_accuracy option, e.g. --scenes utm_camera,slivers]
#
# Builds speed_accuracy (Release, in $MORTAR_BUILD_DIR, default build/) if needed, runs it, writes
# OUT/speed_accuracy.csv and draws OUT/speed_accuracy.png with Debian's python3-matplotlib
# (installed when missing and apt-get can). Speeds are medians of --repeats passes on all cores;
# figures taken under load are not to be trusted: the load average is printed at start and end.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=${MORTAR_BUILD_DIR:-$root/build}
size=bench; repeats=3; out=$root/docs; extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --size) size=$2; shift 2 ;;
    --repeats) repeats=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --) shift; extra+=("$@"); break ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
if [ ! -x "$build/bin/speed_accuracy" ]; then
  cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
cmake --build "$build" --target speed_accuracy >/dev/null
if ! /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-matplotlib
  else
    echo "speed_accuracy: python3-matplotlib is missing (sudo apt-get install python3-matplotlib)" >&2
    exit 1
  fi
fi
mkdir -p "$out"
echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores" >&2
"$build/bin/speed_accuracy" --size "$size" --repeats "$repeats" --csv "$out/speed_accuracy.csv" \
  "${extra[@]}"
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
/usr/bin/python3 "$root/tests/bench/plot_speed_accuracy.py" "$out/speed_accuracy.csv" \
  "$out/speed_accuracy.png"
echo "wrote $out/speed_accuracy.csv and $out/speed_accuracy.png" >&2
