"""Cluster traffic and throughput of mortard on the simulated cluster (tests/cluster/cluster.sh).

Run inside cluster.sh from the source tree (MORTAR_BIN_DIR: the build's bin, by default
build/bin), e.g. (docs/benchmarks.md, Across hosts):
  tests/cluster/cluster.sh --hosts 3 --rate 100mbit -- /usr/bin/python3 \\
      tests/bench/cluster_bench.py --base-bin /path/to/old/build/bin --repeat 3

For each ray set (camera: from 200 m up, steeply down; horizontal: from 1.5 m above the ground,
elevation 0-5 degrees, any azimuth) and each build (this one, and --base-bin's where given, in
turns A B A B on the same rays), it starts mortard at one rank a host, sends the rays from the
root namespace (outside the cluster) split evenly over the gateways SceneInfo.gateways lists
(one mortar-query a gateway, at once; a build without that field has rank 0 alone), and prints:
  - per host, its link's bytes in and out (the veth's counters) less its clients' share (the
    root namespace's link, split evenly over the gateways), per ray: the cluster traffic;
  - for a build with GetStats, each rank's MPI bytes to and from other hosts per ray (exact
    payload, no TCP/IP headers), as a cross-check;
  - rays/s of the whole run (rays / the clients' wall time), median over --repeat runs.
A benchmark: it prints figures and asserts nothing."""

import argparse
import json
import math
import os
import random
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
# The test helpers read these; a run from the source tree gets them here.
os.environ.setdefault("MORTAR_SOURCE_DIR", os.path.normpath(os.path.join(HERE, "..", "..")))
os.environ.setdefault("MORTAR_BIN_DIR", os.path.join(os.environ["MORTAR_SOURCE_DIR"], "build",
                                                     "bin"))
sys.path.insert(0, os.path.join(HERE, "..", "cluster"))
from cluster_test_util import (BIN_DIR, cluster, namespace_of, read, run,  # noqa: E402
                               wait_for, workdir)


def link_bytes(namespace, ifname="eth0"):
    args = ["ip"] + (["-n", namespace] if namespace else []) + ["-s", "-j", "link", "show", ifname]
    r = run(args)
    stats = json.loads(r.stdout)[0]["stats64"]
    return stats["rx"]["bytes"] + stats["tx"]["bytes"]


def root_link():
    for entry in json.loads(run(["ip", "-j", "addr"]).stdout):
        for a in entry.get("addr_info", []):
            if a.get("local", "").endswith(".254"):
                return entry["ifname"]
    raise RuntimeError("no root link on the cluster's subnet")


def start(bin_dir, mpirun, np, args, log_path):
    out = open(log_path, "w")
    proc = subprocess.Popen(mpirun + ["-np", str(np), bin_dir + "/mortard"] + args, stdout=out,
                            stderr=subprocess.STDOUT, start_new_session=True)
    wait_for(lambda: "serving " in read(log_path), 600, "mortard serving",
             alive=lambda: proc.poll() is None, detail=lambda: read(log_path))
    return proc, out


def stop(proc, out):
    # SIGTERM to rank 0 through mpirun's tree: the ranks stop gracefully.
    subprocess.run(["pkill", "-TERM", "-f", "bin/mortard --mesh"], check=False)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    out.close()


def query(bin_dir, address, argv):
    r = run([bin_dir + "/mortar-query", "--server", address, "--wait", "60"] + argv, timeout_s=900)
    if r.returncode != 0:
        raise RuntimeError(f"mortar-query {argv} on {address}: {r.stdout}")
    return r.stdout


def gateways(bin_dir, address):
    info = json.loads(query(bin_dir, address, ["info"]))
    return info.get("gateways") or [address]


def stats(bin_dir, address):
    r = run([bin_dir + "/mortar-query", "--server", address, "stats"])
    return json.loads(r.stdout) if r.returncode == 0 else None


def write_sets(d, bin_dir, address, bbox, n, seed):
    """camera.csv and horizontal.csv, n rays each; the horizontal rays start 1.5 m above the
    ground, found by tracing down."""
    rng = random.Random(seed)
    x0, y0, z0, x1, y1, z1 = bbox
    m = 0.05 * (x1 - x0)
    points = [(rng.uniform(x0 + m, x1 - m), rng.uniform(y0 + m, y1 - m)) for _ in range(2 * n)]
    with open(d + "/down.csv", "w") as f:
        for x, y in points:
            f.write(f"{x!r},{y!r},{z1 + 50!r},0,0,-1\n")
    query(bin_dir, address, ["intersect", "--rays", d + "/down.csv", "--out", d + "/down.hits.csv"])
    ground = []
    with open(d + "/down.hits.csv") as f:
        for line, (x, y) in zip(f.readlines()[1:], points):
            fields = line.split(",")  # ray,hit,t,...
            if fields[1] == "1":
                ground.append((x, y, z1 + 50 - float(fields[2])))
    with open(d + "/horizontal.csv", "w") as f:
        for x, y, z in ground[:n]:
            az, el = rng.uniform(0, 2 * math.pi), math.radians(rng.uniform(0, 5))
            f.write(f"{x!r},{y!r},{z + 1.5!r},{math.cos(el) * math.cos(az)!r},"
                    f"{math.cos(el) * math.sin(az)!r},{math.sin(el)!r}\n")
    with open(d + "/camera.csv", "w") as f:
        for _ in range(n):
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            f.write(f"{x!r},{y!r},{z1 + 200!r},{rng.uniform(-0.2, 0.2)!r},"
                    f"{rng.uniform(-0.2, 0.2)!r},-1\n")


def split(path, parts):
    lines = open(path).readlines()
    names = []
    for k in range(parts):
        name = f"{path}.{parts}.{k}.csv"
        with open(name, "w") as f:
            f.writelines(lines[k::parts])
        names.append(name)
    return names, len(lines)


def measure(bin_dir, targets, rays_path, hosts, root_if, d):
    """One run: clients at once, one a gateway. Returns (rays, seconds, per-host bytes, stats)."""
    parts, n = split(rays_path, len(targets))
    time.sleep(1.0)  # the other ranks' counters of what came before, by their heartbeats
    before = [link_bytes(namespace_of(h)) for h in hosts] + [link_bytes(None, root_if)]
    stats_before = stats(bin_dir, targets[0])
    t0 = time.monotonic()
    clients = [subprocess.Popen([bin_dir + "/mortar-query", "--server", t, "intersect", "--rays",
                                 p, "--out", f"{d}/out.{k}.hits"], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
               for k, (t, p) in enumerate(zip(targets, parts))]
    for c in clients:
        output, _ = c.communicate(timeout=900)
        if c.returncode != 0:
            raise RuntimeError("a client failed: " + output)
    seconds = time.monotonic() - t0
    time.sleep(1.0)  # a heartbeat brings every rank's counters
    after = [link_bytes(namespace_of(h)) for h in hosts] + [link_bytes(None, root_if)]
    stats_after = stats(bin_dir, targets[0])
    delta = [a - b for a, b in zip(after, before)]
    client = delta[-1]
    gateway_hosts = {t.rsplit(":", 1)[0] for t in targets}
    share = client / len(gateway_hosts)
    cluster_bytes = [delta[i] - (share if hosts[i] in gateway_hosts else 0)
                     for i in range(len(hosts))]
    mpi = None
    if stats_before and stats_after:
        mpi = []
        for a, b in zip(stats_after["ranks"], stats_before["ranks"]):
            mpi.append(sum(int(a.get(k, 0)) - int(b.get(k, 0))
                           for k in ("mpi_bytes_sent_off_host", "mpi_bytes_received_off_host")))
    return n, seconds, cluster_bytes, client, mpi


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--base-bin", default="", help="an older build's bin folder to compare with")
    p.add_argument("--grid", type=int, default=141, help="mortar-mesh generate --grid (3x3 tiles)")
    p.add_argument("--rays", type=int, default=50000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--sets", default="camera,horizontal")
    args = p.parse_args()
    c = cluster()
    hosts, np = c.hosts, c.np
    d = workdir()
    mesh = d + "/land.mesh"
    run([BIN_DIR + "/mortar-mesh", "generate", "-o", mesh, "--grid", str(args.grid), "--tiles",
         "3x3", "--vegetation", "0.5", "--seed", "7"], timeout_s=600)
    info = json.loads(run([BIN_DIR + "/mortar-mesh", "info", "--json", mesh]).stdout)
    root_if = root_link()
    builds = [("this build", BIN_DIR)] + ([("base", args.base_bin)] if args.base_bin else [])
    common = ["--mesh", mesh, "--listen", "0.0.0.0:0", "--allow-insecure"]
    results = {}
    wrote_sets = False
    for r in range(args.repeat):
        for label, bin_dir in (builds if r % 2 == 0 else builds[::-1]):
            extra = c.advertise if bin_dir == BIN_DIR else []
            cache = f"{d}/cache-{label.replace(' ', '_')}"
            proc, out = start(bin_dir, c.mpirun, np, common + ["--cache", cache] + extra,
                              f"{d}/{label.replace(' ', '_')}.log")
            try:
                address = f"{hosts[0]}:" + read(f"{d}/{label.replace(' ', '_')}.log").split(
                    "mortard: listening on ")[1].split()[0].rsplit(":", 1)[1]
                targets = gateways(bin_dir, address)
                if not wrote_sets:
                    write_sets(d, bin_dir, address, info["bbox"], args.rays, 11)
                    wrote_sets = True
                for s in args.sets.split(","):
                    got = measure(bin_dir, targets, f"{d}/{s}.csv", hosts, root_if, d)
                    results.setdefault((label, s), []).append(got)
                    n, sec, cb, client, mpi = got
                    print(f"[{label}, {s}, run {r + 1}] {n} rays in {sec:.2f} s "
                          f"({n / sec:.0f} rays/s) through {len(targets)} gateways; cluster "
                          f"B/ray by host {[round(b / n) for b in cb]}; client B/ray "
                          f"{client / n:.0f}" + (f"; MPI off-host B/ray by rank "
                                                 f"{[round(b / n) for b in mpi]}" if mpi else ""),
                          flush=True)
            finally:
                stop(proc, out)
    print(f"\n{len(hosts)} hosts x 1 rank, {info['facet_count']} facets, {args.rays} rays, "
          f"median of {args.repeat}:")
    print("| build | rays | rays/s | cluster B/ray, each host (link less clients) | "
          "MPI off-host B/ray, each rank |")
    print("|---|---|---|---|---|")
    for (label, s), runs in results.items():
        rate = statistics.median(n / sec for n, sec, _, _, _ in runs)
        by_host = [round(statistics.median(cb[i] / n for n, _, cb, _, _ in runs))
                   for i in range(len(hosts))]
        mpi = ([round(statistics.median(m[i] / n for n, _, _, _, m in runs))
                for i in range(len(runs[0][4]))] if runs[0][4] else "-")
        print(f"| {label} | {s} | {rate:.0f} | {by_host} | {mpi} |")
    run(["rm", "-rf", d])


if __name__ == "__main__":
    main()
