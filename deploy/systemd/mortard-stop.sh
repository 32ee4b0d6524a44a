#!/usr/bin/env bash
# ExecStop of mortard.service: the graceful stop. A SIGTERM to mpirun (what systemd would send)
# makes Open MPI abort the job with status 1; a SIGTERM to rank 0 lets the calls in flight finish,
# every rank finalises and mpirun exits 0. Waits for the main process (mortard-run.sh, which ends
# with mpirun, or mpirun itself) to exit, so that the kill systemd sends after ExecStop finds
# nothing left; after $MORTAR_STOP_TIMEOUT seconds (default 90) it gives up with status 1 and
# leaves the rest to systemd.
#
#   mortard-stop.sh PID_FILE [MAIN_PID]
#
# Without MAIN_PID (systemd passes $MAINPID, empty when the job is already gone) it waits for
# rank 0 alone.
set -euo pipefail

pid_file=${1:?usage: mortard-stop.sh PID_FILE [MAIN_PID]}
mpirun_pid=${2:-}
timeout=${MORTAR_STOP_TIMEOUT:-90}

is_mortard() { [[ $1 =~ ^[0-9]+$ ]] && [ "$(cat "/proc/$1/comm" 2>/dev/null)" = mortard ]; }

# Alive and not a zombie: a process that exited counts as gone before its parent reaps it.
running() {
  local stat
  stat=$(cat "/proc/$1/stat" 2>/dev/null) || return 1
  stat=${stat##*) }
  [ "${stat%% *}" != Z ]
}

# The processes under the main process (mortard-run.sh, then mpirun, then this host's ranks).
descendants() {
  local child
  for child in $(cat "/proc/$1"/task/*/children 2>/dev/null || true); do
    echo "$child"
    descendants "$child"
  done
}
local_ranks() { descendants "$mpirun_pid"; }

rank0=$(cat "$pid_file" 2>/dev/null || true)
rank0=${rank0//[[:space:]]/}
waited_for=$mpirun_pid
if is_mortard "$rank0"; then
  kill -TERM "$rank0" || true
  waited_for=${mpirun_pid:-$rank0}
elif [ -n "$mpirun_pid" ]; then
  # No rank 0 to signal (a stale pid file after a crash names some other process, so it is never
  # trusted blindly): a SIGTERM to every rank on this host stops the job gracefully too.
  for pid in $(local_ranks); do
    if is_mortard "$pid"; then kill -TERM "$pid" || true; fi
  done
else
  echo "mortard-stop: no rank 0 in $pid_file and no mpirun pid; nothing to stop" >&2
  exit 0
fi

deadline=$((SECONDS + timeout))
while running "$waited_for"; do
  if [ "$SECONDS" -ge "$deadline" ]; then
    echo "mortard-stop: pid $waited_for still running ${timeout} s after SIGTERM" >&2
    exit 1
  fi
  sleep 0.2
done
