#!/usr/bin/env bash
#SBATCH --job-name=mortard
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --output=mortard-%j.out
#SBATCH --signal=B:TERM@120
#SBATCH --no-kill
#
# One mortard job across the nodes of a Slurm allocation. mpirun (Open MPI reads the allocation
# itself) starts a rank per task, one per node by default so that each rank traces on all of its
# node's cores; rank 0 runs on the first node, beside this script, and serves gRPC there. Once it
# serves, HOST:PORT is written to the address file, which clients on other hosts read:
#
#   cd /shared/mortar && sbatch --nodes=4 deploy/slurm/mortard.sbatch [mortard flags...]
#   build/bin/mortar-query --server "$(cat mortard.address)" info
#   scancel --batch --signal=TERM JOBID      # graceful stop: the job ends COMPLETED, exit 0
#
# A plain `scancel JOBID` signals mpirun too, which makes Open MPI abort the job. Near the time
# limit Slurm sends the graceful SIGTERM itself (--signal above). Submit from (or point MORTAR_HOME
# at) a built checkout on storage every node mounts at the same path.
#
# Settings, from the environment (sbatch passes the submitter's on); arguments to this script go
# to mortard after them and override them:
#   MORTAR_HOME          the checkout (default: the directory sbatch ran in)
#   MORTAR_BIN           its binaries (default: $MORTAR_HOME/build/bin)
#   MORTAR_CONFIG        the TOML settings (default: $MORTAR_HOME/deploy/mortar.toml)
#   MORTAR_MESH          --mesh, on shared storage (default: the config's)
#   MORTAR_CACHE         --cache: the chunk directory, on shared storage, so that every node
#                        reads its chunks from it and the next job skips the partition
#                        (default: the config's)
#   MORTAR_PORT          each node's gateway listens on 0.0.0.0:PORT, over the config's listen
#                        (default: 50051; 0: any free port)
#   MORTAR_ADVERTISE_HOST --advertise-host: the name or address clients reach each node by, with
#                        {host} and {ip:CIDR} (default: each node's hostname)
#   MORTAR_ADDRESS_FILE  where the gateways go, one line HOST:PORT,HOST:PORT,... (default:
#                        mortard.address in the directory sbatch ran in; mortar-query --server
#                        "$(cat mortard.address)"); removed when the job ends
#   MORTAR_MPIRUN_ARGS   more mpirun options, e.g. "--mca btl_tcp_if_include 10.1.0.0/16"
#   MORTAR_TLS_CERT, MORTAR_TLS_KEY, MORTAR_TLS_CLIENT_CA, MORTAR_TOKEN_FILE
#                        --tls-cert, --tls-key, --tls-client-ca, --token-file (docs/operations.md,
#                        Authentication): the gateways listen on 0.0.0.0, so mortard refuses to start
#                        without TLS or tokens (tokens off loopback need TLS too) unless
#   MORTAR_ALLOW_INSECURE=1 passes --allow-insecure
#   MORTAR_RESTARTS      how many times a job that failed (a rank died: mpirun exits non-zero)
#                        is started again, from the cache, within this allocation (default: 3)
#   MORTAR_RESTART_DELAY seconds before each restart (default: 5)
#   MORTAR_HOSTFILE      the hosts to run on, an Open MPI hostfile of "NAME slots=N" lines
#                        (default: the allocation's nodes, SLURM_NTASKS_PER_NODE slots each)
#   MORTAR_ABORT_GRACE   seconds mpirun may outlive a failure its ranks reported before it is
#                        ended (it may wait minutes on a lost host's daemon; default: 30)
#
# A host lost (mortard's log names it, "lost host NAME": its network or the machine gone) is left
# out of the restarts: the job starts again on the hosts left, which read their chunks from the
# cache (--no-kill keeps the allocation when Slurm sees the node fail).
set -euo pipefail

submit_dir=${SLURM_SUBMIT_DIR:-$PWD}
home=${MORTAR_HOME:-$submit_dir}
bin=${MORTAR_BIN:-$home/build/bin}
config=${MORTAR_CONFIG:-$home/deploy/mortar.toml}
address_file=${MORTAR_ADDRESS_FILE:-$submit_dir/mortard.address}
ranks=${SLURM_NTASKS:-${SLURM_JOB_NUM_NODES:-1}}
read -r -a mpirun_args <<< "${MORTAR_MPIRUN_ARGS:-}"

# Rank 0's pid file and mortard's output, on this (the first) node.
run_dir=$(mktemp -d "${TMPDIR:-/tmp}/mortard-${SLURM_JOB_ID:-$$}.XXXXXX")
pid_file=$run_dir/rank0.pid
log=$run_dir/mortard.log

args=(--config "$config" --listen "0.0.0.0:${MORTAR_PORT:-50051}" --pid-file "$pid_file")
if [ -n "${MORTAR_ADVERTISE_HOST:-}" ]; then args+=(--advertise-host "$MORTAR_ADVERTISE_HOST"); fi
if [ -n "${MORTAR_MESH:-}" ]; then args+=(--mesh "$MORTAR_MESH"); fi
if [ -n "${MORTAR_CACHE:-}" ]; then args+=(--cache "$MORTAR_CACHE"); fi
if [ -n "${MORTAR_TLS_CERT:-}" ]; then args+=(--tls-cert "$MORTAR_TLS_CERT"); fi
if [ -n "${MORTAR_TLS_KEY:-}" ]; then args+=(--tls-key "$MORTAR_TLS_KEY"); fi
if [ -n "${MORTAR_TLS_CLIENT_CA:-}" ]; then args+=(--tls-client-ca "$MORTAR_TLS_CLIENT_CA"); fi
if [ -n "${MORTAR_TOKEN_FILE:-}" ]; then args+=(--token-file "$MORTAR_TOKEN_FILE"); fi
if [ "${MORTAR_ALLOW_INSECURE:-0}" = 1 ]; then args+=(--allow-insecure); fi
restarts=${MORTAR_RESTARTS:-3}
restart_delay=${MORTAR_RESTART_DELAY:-5}
abort_grace=${MORTAR_ABORT_GRACE:-30}

# The hosts: a hostfile given, or this allocation's nodes (written only once one is lost; until
# then mpirun reads the allocation itself).
hosts=$run_dir/hosts
if [ -n "${MORTAR_HOSTFILE:-}" ]; then
  grep -v '^[[:space:]]*\(#\|$\)' "$MORTAR_HOSTFILE" > "$hosts"
elif [ -n "${SLURM_JOB_NODELIST:-}" ] && command -v scontrol > /dev/null; then
  scontrol show hostnames "$SLURM_JOB_NODELIST" |
    sed "s/\$/ slots=${SLURM_NTASKS_PER_NODE%%(*}/; s/slots= *\$/slots=1/" > "$hosts"
fi
use_hostfile=${MORTAR_HOSTFILE:+1}
# The ranks of the hostfile's slots (each line's slots=N, 1 where none is given).
slots() { awk '{n = 1; for (i = 2; i <= NF; i++) if ($i ~ /^slots=/) n = substr($i, 7); s += n}
               END {print s + 0}' "$hosts"; }
if [ -n "$use_hostfile" ]; then ranks=$(slots); fi

address=""
# The address file goes with the job, unless another job has written its own there since.
cleanup() {
  if [ -n "$address" ] && [ "$(cat "$address_file" 2>/dev/null)" = "$address" ]; then
    rm -f "$address_file"
  fi
  rm -rf "$run_dir"
}
trap cleanup EXIT

echo "mortard.sbatch: job ${SLURM_JOB_ID:-none} on ${SLURM_JOB_NODELIST:-$(hostname)}, $ranks ranks"

# SIGTERM to rank 0 stops every rank gracefully and mpirun exits 0; a SIGTERM to mpirun would
# abort the job. Rank 0 writes its pid file right after MPI starts, so a stop that comes sooner
# waits for it.
stopping=""
mpirun_pid=""
stop() {
  local i
  stopping=1
  for ((i = 0; i < 300; i++)); do
    if [ -s "$pid_file" ] || ! kill -0 "$mpirun_pid" 2>/dev/null; then break; fi
    sleep 0.1
  done
  echo "mortard.sbatch: stopping rank 0 (pid $(cat "$pid_file" 2>/dev/null))"
  kill -TERM "$(cat "$pid_file" 2>/dev/null)" 2>/dev/null || true
}
trap stop TERM INT

# One run of the job: mpirun until it exits; its status in $status.
run_once() {
  : > "$log"
  rm -f "$pid_file"
  address=""
  # --bind-to none: the ranks trace with threads on all the cores they are given. stdout and
  # stderr go to the job's output and to $log, which is read below for the gateways and readiness.
  local where=()
  if [ -n "$use_hostfile" ]; then where=(--hostfile "$hosts"); fi
  mpirun -np "$ranks" "${where[@]}" --bind-to none "${mpirun_args[@]}" "$bin/mortard" \
    "${args[@]}" "$@" > >(tee -a "$log") 2>&1 &
  mpirun_pid=$!

  # Rank 0's serving line, once the scene is loaded and the service answers, lists every node's
  # gateway as clients reach it (port 0 asks each for a free one): the address file gets them.
  while [ -z "$stopping" ] && kill -0 "$mpirun_pid" 2>/dev/null; do
    address=$(sed -n 's/.*serving  .* gateways \([^ ]*\)$/\1/p' "$log" 2>/dev/null | head -n 1 ||
      true)
    if [ -n "$address" ]; then
      echo "$address" > "$address_file.tmp"
      mv "$address_file.tmp" "$address_file"
      echo "mortard.sbatch: serving at $address (written to $address_file)"
      break
    fi
    sleep 0.5
  done

  # Until mpirun has exited. Once a rank reported the job failed (a host lost: every rank ends
  # itself), mpirun may still wait minutes on the lost host's daemon; it gets $abort_grace s.
  local failed_at=""
  while kill -0 "$mpirun_pid" 2>/dev/null; do
    if [ -z "$failed_at" ] && grep -q "serving failed" "$log"; then failed_at=$SECONDS; fi
    if [ -n "$failed_at" ] && [ $((SECONDS - failed_at)) -ge "$abort_grace" ]; then
      echo "mortard.sbatch: mpirun still running $abort_grace s after the job failed; ending it"
      kill -KILL "$mpirun_pid" 2>/dev/null || true
    fi
    sleep 0.5
  done
  status=0
  wait "$mpirun_pid" || status=$?
  wait  # for tee, so that the job's output is complete
  echo "mortard.sbatch: mpirun exited with status $status"
}

# The hosts a failed run's log names as lost leave the hostfile; false when none is left.
drop_lost_hosts() {
  local lost
  lost=$(sed -n 's/.*lost host \([^ ]*\) (rank.*/\1/p' "$log" | sort -u)
  [ -n "$lost" ] || return 0
  if [ ! -s "$hosts" ]; then
    echo "mortard.sbatch: lost $(echo $lost), but no host list to leave them out of" >&2
    return 0
  fi
  local name
  for name in $lost; do
    awk -v h="$name" '$1 != h' "$hosts" > "$hosts.new" && mv "$hosts.new" "$hosts"
  done
  use_hostfile=1
  ranks=$(slots)
  echo "mortard.sbatch: lost $(echo $lost); restarting on $(awk '{print $1}' "$hosts" |
    paste -sd ' ') ($ranks ranks)"
  [ "$ranks" -gt 0 ]
}

# A failure (a rank killed, a host lost: mpirun exits non-zero) restarts the job from the cache,
# without the hosts lost, at most $restarts times; a graceful stop or a clean exit ends it.
attempt=0
for (( ; ; )); do
  run_once "$@"
  if [ "$status" -eq 0 ] || [ -n "$stopping" ] || [ "$attempt" -ge "$restarts" ]; then break; fi
  drop_lost_hosts || break
  attempt=$((attempt + 1))
  # Clients must not reach a dead address meanwhile.
  if [ -n "$address" ] && [ "$(cat "$address_file" 2>/dev/null)" = "$address" ]; then
    rm -f "$address_file"
  fi
  echo "mortard.sbatch: restart $attempt of $restarts in $restart_delay s"
  sleep "$restart_delay" &
  wait $! || true
  if [ -n "$stopping" ]; then break; fi
done
exit "$status"
