#!/usr/bin/env bash
# A simulated cluster on one machine (root): H hosts as Linux network namespaces, each with its
# own address on one bridge, its own loopback and its own UTS hostname, so that Open MPI sees
# distinct nodes and never uses shared memory between them; an Open MPI rsh agent that runs a
# command on a host as ssh would (in its namespaces, with a login's clean environment).
#
#   tests/cluster/cluster.sh --hosts 3 [--ranks-per-host 1] [--rate 100mbit] [--per-host-disk]
#                            -- COMMAND...
#
# runs COMMAND in the root namespace with the cluster up and removes everything it made when
# COMMAND ends, however it ends. COMMAND sees:
#   MORTAR_CLUSTER_MPIRUN  the mpirun words that start ranks on the hosts (append -np N PROGRAM)
#   MORTAR_CLUSTER_MPIRUN_ARGS, MORTAR_CLUSTER_HOSTFILE  the same in two parts: the options but
#                          the hostfile, and the hostfile (lines "mortar-hI slots=R")
#   MORTAR_CLUSTER_DIR     the cluster's state (hostfile, agent, hosts.map: name, network
#                          namespace, UTS namespace, address, mount namespace or -)
#   MORTAR_CLUSTER_HOSTS   the hosts' addresses, space-separated (10.77.0.1 ...); host I is
#                          10.77.0.I, named mortar-hI
#   MORTAR_CLUSTER_RANKS_PER_HOST  the ranks mpirun places on each host
#   MORTAR_CLUSTER_LOCAL   with --per-host-disk: a directory that is each host's own disk (a
#                          mount namespace a host binds its own folder there); the command sees
#                          host I's as $MORTAR_CLUSTER_DIR/disk/hI
# Exits 77 (CTest's skip code), saying why, where namespaces cannot be made.
set -euo pipefail
hosts=3 per_host=1 rate="" per_host_disk=""
while [ $# -gt 0 ]; do
  case $1 in
    --hosts) hosts=$2; shift 2 ;;
    --ranks-per-host) per_host=$2; shift 2 ;;
    --rate) rate=$2; shift 2 ;;
    --per-host-disk) per_host_disk=1; shift ;;
    --) shift; break ;;
    *) echo "cluster.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ $# -gt 0 ] || { echo "cluster.sh: give a command after --" >&2; exit 2; }
skip() { echo "cluster.sh: skipped: $*" >&2; exit 77; }
[ "$(id -u)" -eq 0 ] || skip "network namespaces need root"
for tool in ip tc unshare nsenter mpirun; do
  command -v "$tool" > /dev/null || skip "$tool is not installed"
done
subnet=10.77.0
if ip -o addr show | grep -q " $subnet\."; then
  echo "cluster.sh: $subnet.0/24 is already in use (a cluster left behind?)" >&2
  exit 1
fi

tag=mc$$
state=/run/mortar-cluster/$$
started=()
# A process and its descendants, children first: what the command started (mpirun, servers).
tree() {
  local pid=$1 child
  for child in $(cat /proc/"$pid"/task/*/children 2> /dev/null); do tree "$child"; done
  echo "$pid"
}
cleanup() {
  local status=$?
  set +e
  local pids=""
  for pid in "${started[@]}"; do pids="$pids $(tree "$pid")"; done
  for pid in $pids; do kill -TERM "$pid" 2> /dev/null; done
  for _ in 1 2 3 4 5 6 7 8 9 10; do
    alive=""
    for pid in $pids; do kill -0 "$pid" 2> /dev/null && alive=1; done
    [ -n "$alive" ] || break
    sleep 0.2
  done
  for pid in $pids; do kill -KILL "$pid" 2> /dev/null; done
  for i in $(seq 1 "$hosts"); do
    for pid in $(ip netns pids "$tag-h$i" 2> /dev/null); do kill -KILL "$pid" 2> /dev/null; done
    ip netns del "$tag-h$i" 2> /dev/null
    umount "$state/uts/h$i" 2> /dev/null
    umount "$state/mnt/h$i" 2> /dev/null
  done
  umount "$state/mnt" 2> /dev/null
  ip netns del "$tag-sw" 2> /dev/null
  ip link del "$tag-r" 2> /dev/null
  rm -rf "$state"
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

mkdir -p "$state/uts"
if [ -n "$per_host_disk" ]; then
  # Mount namespaces kept by bind mounts under a private mount of their own.
  mkdir -p "$state/mnt" "$state/local"
  mount --bind "$state/mnt" "$state/mnt" && mount --make-private "$state/mnt" ||
    skip "cannot make a private mount for the hosts' mount namespaces"
fi
ip netns add "$tag-sw" 2> /dev/null || skip "cannot create a network namespace"
ip -n "$tag-sw" link set lo up
ip -n "$tag-sw" link add br0 type bridge ||
  skip "cannot create a bridge (the kernel's bridge module)"
ip -n "$tag-sw" link set br0 up
# The bridge lives in a namespace of its own, whose firewall is empty (the root namespace's may
# drop bridged frames). The root namespace joins it too: mpirun and the clients run there.
ip link add "$tag-r" type veth peer name root netns "$tag-sw" ||
  skip "cannot create a veth pair (the kernel's veth module)"
ip addr add "$subnet.254/24" dev "$tag-r"
ip link set "$tag-r" up
ip -n "$tag-sw" link set root master br0 up
: > "$state/hostfile"
: > "$state/hosts.map"
addresses=""
for i in $(seq 1 "$hosts"); do
  ns=$tag-h$i
  ip netns add "$ns"
  ip -n "$ns" link set lo up
  ip -n "$ns" link add eth0 type veth peer name "h$i" netns "$tag-sw"
  ip -n "$ns" addr add "$subnet.$i/24" dev eth0
  ip -n "$ns" link set eth0 up
  ip -n "$tag-sw" link set "h$i" master br0 up
  # A UTS namespace kept by a bind mount, not by a process: the host's own hostname.
  touch "$state/uts/h$i"
  unshare --uts="$state/uts/h$i" hostname "mortar-h$i" || skip "cannot create a UTS namespace"
  mount_ns=-
  if [ -n "$per_host_disk" ]; then
    # The host's own disk: its folder bound at $state/local in a mount namespace of its own.
    mkdir -p "$state/disk/h$i"
    touch "$state/mnt/h$i"
    unshare --mount="$state/mnt/h$i" --propagation private \
      mount --bind "$state/disk/h$i" "$state/local" || skip "cannot create a mount namespace"
    mount_ns=$state/mnt/h$i
  fi
  if [ -n "$rate" ]; then
    # Both directions of the host's link; tbf on a veth wants a burst above a GSO segment.
    for side in "$ns eth0" "$tag-sw h$i"; do
      read -r side_ns side_dev <<< "$side"
      tc -n "$side_ns" qdisc add dev "$side_dev" root tbf rate "$rate" burst 256kb latency 50ms ||
        skip "cannot limit a link's rate (tc's tbf qdisc)"
    done
  fi
  # Open MPI knows the hosts by name (what each one's ranks call their host) and never resolves
  # them: it reaches them through the agent, and their daemons call back to mpirun's address.
  echo "mortar-h$i slots=$per_host" >> "$state/hostfile"
  echo "mortar-h$i $ns $state/uts/h$i $subnet.$i $mount_ns" >> "$state/hosts.map"
  addresses="$addresses $subnet.$i"
done

# The rsh agent: Open MPI calls it as it would call ssh (options, then the host, then the
# command). It enters the host's namespaces and runs the command with a login's environment, as
# ssh would: what the ranks need comes with mpirun -x.
cat > "$state/agent" << AGENT
#!/bin/sh
while [ \$# -gt 0 ]; do case \$1 in -*) shift ;; *) break ;; esac; done
host=\$1; shift
line=\$(grep "^\$host " "$state/hosts.map") || { echo "agent: unknown host \$host" >&2; exit 255; }
set -- \$line "\$@"
ns=\$2 uts=\$3 mnt=\$5; shift 5
if [ "\$mnt" = - ]; then mount=""; else mount=--mount=\$mnt; fi
exec nsenter --net=/run/netns/\$ns --uts=\$uts \$mount -- env -i HOME=/root USER=root LOGNAME=root \
  SHELL=/bin/sh PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin /bin/sh -c "\$*"
AGENT
chmod +x "$state/agent"

# TCP between hosts on the cluster's subnet only; ob1, and no UCX (built into Debian's Open MPI).
export MORTAR_CLUSTER_MPIRUN_ARGS="--map-by ppr:$per_host:node \
--bind-to none --mca plm_rsh_agent $state/agent --mca plm_rsh_no_tree_spawn 1 --mca pml ob1 \
--mca osc ^ucx --mca btl tcp,vader,self --mca btl_tcp_if_include $subnet.0/24 \
--mca oob_tcp_if_include $subnet.0/24 --mca oob_tcp_keepalive_time 5 \
--mca oob_tcp_keepalive_intvl 2 --mca oob_tcp_keepalive_probes 3 -x OMPI_ALLOW_RUN_AS_ROOT \
-x OMPI_ALLOW_RUN_AS_ROOT_CONFIRM \
-x LD_LIBRARY_PATH"
# A sanitized build's settings reach the ranks as they would over ssh: named on mpirun's line.
for name in ASAN_OPTIONS UBSAN_OPTIONS LSAN_OPTIONS; do
  [ -z "${!name:-}" ] || MORTAR_CLUSTER_MPIRUN_ARGS="$MORTAR_CLUSTER_MPIRUN_ARGS -x $name"
done
export MORTAR_CLUSTER_HOSTFILE=$state/hostfile
export MORTAR_CLUSTER_MPIRUN="mpirun --hostfile $state/hostfile $MORTAR_CLUSTER_MPIRUN_ARGS"
export MORTAR_CLUSTER_DIR=$state MORTAR_CLUSTER_HOSTS=${addresses# }
export MORTAR_CLUSTER_RANKS_PER_HOST=$per_host MORTAR_CLUSTER_SUBNET=$subnet.0/24
if [ -n "$per_host_disk" ]; then export MORTAR_CLUSTER_LOCAL=$state/local; fi
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export LD_LIBRARY_PATH=${LD_LIBRARY_PATH:-}
"$@" &
started+=($!)
wait "${started[0]}"
