#!/usr/bin/env bash
# ExecStart of mortard.service: one run of the job under mpirun, the main process systemd
# watches; Restart=on-failure runs it again.
#
#   mortard-run.sh RUNTIME_DIR [mortard options...]
#
# Settings from the unit's environment: MORTAR_BIN, MORTAR_CONFIG, MORTAR_MPIRUN_ARGS, and
# either MORTAR_HOSTFILE (an Open MPI hostfile, "NAME slots=N" lines: a job across hosts) or
# MORTAR_NP (ranks on this host). Rank 0's pid file is RUNTIME_DIR/mortard.pid.
#
# A host mortard's log names as lost ("lost host NAME": its network or the machine gone) is
# written to RUNTIME_DIR/lost-hosts and left out of every later run until the service is stopped
# (systemctl stop clears the runtime directory; RuntimeDirectoryPreserve=restart keeps it over
# restarts), so that the restart serves from the hosts left, from the cache. Once the ranks
# report the job failed, mpirun gets MORTAR_ABORT_GRACE seconds (30) to exit before it is
# ended: it may wait minutes on a lost host's daemon.
set -euo pipefail

dir=${1:?usage: mortard-run.sh RUNTIME_DIR [mortard options...]}
shift
bin=${MORTAR_BIN:?MORTAR_BIN is not set}
config=${MORTAR_CONFIG:?MORTAR_CONFIG is not set}
abort_grace=${MORTAR_ABORT_GRACE:-30}
read -r -a mpirun_args <<< "${MORTAR_MPIRUN_ARGS:-}"
log=$dir/mortard.log
lost_file=$dir/lost-hosts
touch "$lost_file"
: > "$log"
# Lines of stdin whose first word is not in $lost_file.
not_lost() {
  awk -v lost="$(paste -sd ' ' "$lost_file")" \
    'BEGIN {n = split(lost, l, " "); for (i = 1; i <= n; i++) skip[l[i]] = 1} !($1 in skip)'
}

where=(-np "${MORTAR_NP:-1}")
if [ -n "${MORTAR_HOSTFILE:-}" ]; then
  hosts=$dir/hosts
  grep -v '^[[:space:]]*\(#\|$\)' "$MORTAR_HOSTFILE" | not_lost > "$hosts"
  ranks=$(awk '{n = 1; for (i = 2; i <= NF; i++) if ($i ~ /^slots=/) n = substr($i, 7); s += n}
               END {print s + 0}' "$hosts")
  if [ "$ranks" -eq 0 ]; then
    echo "mortard-run: every host of $MORTAR_HOSTFILE was lost ($(paste -sd ' ' "$lost_file"));" \
      "stop the service to try them all again" >&2
    exit 1
  fi
  if [ -s "$lost_file" ]; then
    echo "mortard-run: leaving out the lost $(paste -sd ' ' "$lost_file"); on" \
      "$(awk '{print $1}' "$hosts" | paste -sd ' ') ($ranks ranks)"
  fi
  where=(--hostfile "$hosts" -np "$ranks")
fi

mpirun "${where[@]}" "${mpirun_args[@]}" "$bin/mortard" --config "$config" \
  --pid-file "$dir/mortard.pid" "$@" > >(tee -a "$log") 2>&1 &
mpirun_pid=$!
# systemd's SIGTERM (when ExecStop did not end the job) goes on to mpirun, as if it were the
# main process.
trap 'kill -TERM "$mpirun_pid" 2> /dev/null || true' TERM INT

failed_at=""
while kill -0 "$mpirun_pid" 2> /dev/null; do
  if [ -z "$failed_at" ] && grep -q "serving failed" "$log"; then failed_at=$SECONDS; fi
  if [ -n "$failed_at" ] && [ $((SECONDS - failed_at)) -ge "$abort_grace" ]; then
    echo "mortard-run: mpirun still running $abort_grace s after the job failed; ending it"
    kill -KILL "$mpirun_pid" 2> /dev/null || true
  fi
  sleep 0.5
done
status=0
wait "$mpirun_pid" || status=$?
wait  # for tee
if [ "$status" -ne 0 ]; then
  lost=$(sed -n 's/.*lost host \([^ ]*\) (rank.*/\1/p' "$log" | sort -u | not_lost)
  if [ -n "$lost" ]; then echo "$lost" >> "$lost_file"; fi
  if [ -s "$lost_file" ]; then
    echo "mortard-run: lost hosts so far: $(paste -sd ' ' "$lost_file")"
  fi
fi
exit "$status"
