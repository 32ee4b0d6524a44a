"""mortard on the simulated cluster answers every RPC bit for bit as one rank on one host does.

Run by CTest as `cluster.sh --hosts H --ranks-per-host R -- python3 cluster_serve_test.py`:
a landscape with plants and materials; a reference mortard at np 1 in this (the root)
namespace; then mortard on the H hosts (a gateway on each, listening on its host's addresses),
asked the same questions by mortar-query from the root namespace, over the bridge, through
every gateway SceneInfo.gateways lists (on a restart, through the last):
  Intersect and Occluded (one message), IntersectStream and OccludedStream (many), f32 and f64
  rays, IntersectAll, TraceCamera and the same frame through IntersectStream, FacetQuery (sky
  view and sun), GetFacets + Occluded (skyview --via-rays), SceneInfo.
Every answer file must equal the reference byte for byte. The cluster mortard writes its chunk
cache to a directory every host shares (or, under `cluster.sh --per-host-disk`, to one path that
is each host's own disk: each must then hold the manifest and its ranks' chunks); it is stopped
with SIGTERM (every rank must exit 0), started again, must say it read the cache, and must
answer the same again. With each host's own disk, a third start without the last host finds
its chunks missing, partitions again, rewrites the caches and answers the same too."""

import json
import math
import os
import random
import time

from cluster_test_util import (BIN_DIR, Server, check, cluster, elapsed, landscape, log, main,
                               query, ranks_by_host, read, run, workdir)

CHUNK = ["--min-facets-per-chunk", "1500"]


def write_rays(path, n, seed, bbox, horizontal):
    """n rays over the landscape: from 200 m up, steeply down (a camera's), or from inside the
    landscape's height range, within 5 degrees of the horizon (each crosses many chunks)."""
    rng = random.Random(seed)
    x0, y0, z0, x1, y1, z1 = bbox
    with open(path, "w") as f:
        for _ in range(n):
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            if horizontal:
                z = rng.uniform(z0, z1)
                az, el = rng.uniform(0, 2 * math.pi), math.radians(rng.uniform(-5, 5))
                d = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
                f.write(f"{x!r},{y!r},{z!r},{d[0]!r},{d[1]!r},{d[2]!r}\n")
            else:
                f.write(f"{x!r},{y!r},200,{rng.uniform(-0.2, 0.2)!r},"
                        f"{rng.uniform(-0.2, 0.2)!r},-1\n")


def questions(d, bbox):
    """(name, mortar-query words, output file) for every RPC."""
    cx, cy = (bbox[0] + bbox[3]) / 2, (bbox[1] + bbox[4]) / 2
    camera = ["--eye", f"{cx},{bbox[1] - 40},60", "--look-at", f"{cx},{cy},0", "--size",
              "160x120", "--mode", "facet"]
    stream = ["--max-rays-per-message", "400"]
    q = [
        ("intersect", ["intersect", "--rays", d + "/small.csv", "--out", "{o}/small.hits"]),
        ("occluded", ["occluded", "--rays", d + "/small.csv", "--out", "{o}/small_occ.csv"]),
        ("intersect stream", stream + ["intersect", "--rays", d + "/down.csv", "--out",
                                       "{o}/down.hits"]),
        ("intersect stream, materials", stream + ["intersect", "--rays", d + "/flat.csv",
                                                  "--materials", "--out", "{o}/flat.csv"]),
        ("intersect stream, f32 rays", stream + ["--f32-rays", "intersect", "--rays",
                                                 d + "/flat.csv", "--out", "{o}/flat_f32.csv"]),
        ("occluded stream", stream + ["occluded", "--rays", d + "/flat.csv", "--out",
                                      "{o}/flat_occ.csv"]),
        ("intersect-all", stream + ["intersect-all", "--rays", d + "/flat.csv", "--max-hits",
                                    "5", "--materials", "--out", "{o}/flat_all.csv"]),
        ("TraceCamera", ["render"] + camera + ["--out", "{o}/frame.png", "--ids",
                                               "{o}/frame.ids"]),
        ("camera via IntersectStream", ["render"] + camera + ["--via-rays", "--out",
                                                              "{o}/frame_rays.png", "--ids",
                                                              "{o}/frame_rays.ids"]),
        ("FacetQuery sky view", ["skyview", "--facets", d + "/facets.txt", "--rays-per-facet",
                                 "64", "--out", "{o}/sky.csv"]),
        ("FacetQuery adaptive sky view", ["skyview", "--facets", d + "/facets.txt",
                                          "--rays-per-facet", "256", "--tolerance", "0.05",
                                          "--out", "{o}/sky_adaptive.csv"]),
        ("GetFacets + Occluded", ["skyview", "--facets", d + "/facets.txt", "--via-rays",
                                  "--out", "{o}/sky_rays.csv"]),
        ("FacetQuery sun", ["sun", "--facets", "all", "--dir", "0.4,0.3,0.85", "--two-sided",
                            "--out", "{o}/sun.csv"]),
    ]
    return q


def info_without_ranks(address):
    """SceneInfo less what depends on how many ranks hold the scene: their count and summaries,
    each chunk's rank, the bytes resident (halos differ with the partition) and the gateways."""
    info = json.loads(query(address, ["info"]))
    for key in ("ranks", "rank_summaries", "resident_bytes", "resident_bytes_per_facet",
                "gateways"):
        check(key in info, f"SceneInfo has no {key}", json.dumps(info)[:1000])
        del info[key]
    for chunk in info["chunks"]:
        del chunk["rank"]
    return json.dumps(info, sort_keys=True, indent=1)


def ask(address, qs, out, label):
    os.makedirs(out, exist_ok=True)
    for name, argv in qs:
        t0 = time.monotonic()
        query(address, [a.replace("{o}", out) for a in argv])
        log(f"{label}: {name} ({elapsed(t0)})")
    with open(out + "/info.json", "w") as f:
        f.write(info_without_ranks(address))


def compare(reference, out, label):
    differing = []
    for name in sorted(os.listdir(reference)):
        with open(os.path.join(reference, name), "rb") as a, \
                open(os.path.join(out, name), "rb") as b:
            if a.read() != b.read():
                differing.append(name)
    check(not differing, f"{label}: answers differ from np 1 in {', '.join(differing)}",
          "\n".join(f"--- {n}\n{read(os.path.join(out, n))[:2000]}" for n in differing
                    if n.endswith(".json")))
    log(f"{label}: all {len(os.listdir(reference))} answer files equal np 1's")


def check_own_disks(hosts):
    """Each host's disk holds a cache of its own: the manifest, and the chunks its ranks own
    (every chunk once over the hosts); the shared file system has none at that path."""
    manifests, chunks = set(), []
    for i in range(1, len(hosts) + 1):
        own = f"{os.environ['MORTAR_CLUSTER_DIR']}/disk/h{i}/cache"
        names = sorted(os.listdir(own)) if os.path.isdir(own) else []
        check("manifest.json" in names, f"host {i}'s disk has no cache manifest: {names}")
        manifests.add(read(own + "/manifest.json"))
        mine = [n for n in names if n.endswith(".mchunk")]
        check(mine, f"host {i}'s disk holds no chunk files: {names}")
        chunks += mine
    check(len(manifests) == 1, "the hosts' manifests differ")
    check(len(chunks) == len(set(chunks)), "a chunk file is on two hosts' disks")
    check(not os.path.exists(os.environ["MORTAR_CLUSTER_LOCAL"] + "/cache"),
          "the cache is on the shared file system too")
    log(f"each host's disk holds the manifest and its own chunks ({len(chunks)} in all)")


def check_one_address_refused(mpirun, np, mesh, host, d):
    """Gateways on every host cannot all listen on one host's address: mortard refuses, naming
    the way out, before it loads anything."""
    r = run(mpirun + ["-np", str(np), BIN_DIR + "/mortard", "--mesh", mesh, "--listen",
                      host + ":0", "--allow-insecure"], timeout_s=120)
    said = r.stdout
    check(r.returncode != 0, f"mortard --listen {host}:0 on several hosts started", said)
    for words in ("is one host's address", "0.0.0.0:PORT", "--gateways rank0"):
        check(words in said, f"mortard's refusal of --listen {host}:0 does not say '{words}'", said)
    log(f"--listen {host}:0 with a gateway on each host: refused, naming --gateways rank0")


def test():
    c = cluster()
    mpirun, hosts, per_host, np = c.mpirun, c.hosts, c.per_host, c.np
    d = workdir()
    mesh, bbox = landscape(d)
    write_rays(d + "/small.csv", 200, 1, bbox, horizontal=False)
    write_rays(d + "/down.csv", 3000, 2, bbox, horizontal=False)
    write_rays(d + "/flat.csv", 3000, 3, bbox, horizontal=True)
    with open(d + "/facets.txt", "w") as f:
        f.write("".join(f"{i}\n" for i in range(0, 43000, 97)))
    qs = questions(d, bbox)

    check_one_address_refused(mpirun, np, mesh, hosts[0], d)
    local = [os.environ.get("MORTAR_MPIEXEC", "mpirun"), "-np", "1", "--bind-to", "none"]
    with Server(local, ["--mesh", mesh] + CHUNK, "127.0.0.1", d + "/np1.log",
                d + "/np1.pid") as ref:
        ask(ref.address, qs, d + "/np1", "np 1")
        check(ref.stop() == 0, "the np 1 mortard did not exit 0", read(d + "/np1.log"))

    # A gateway on each host (--gateways node, the default) listens on every address of its host;
    # the client reaches each at the host's own address, across the bridge, as SceneInfo.gateways
    # gives it (--advertise-host {ip:SUBNET}).
    # The cache on storage every host shares, or (cluster.sh --per-host-disk) at one path that
    # is each host's own disk.
    own_disks = os.environ.get("MORTAR_CLUSTER_LOCAL")
    cache = own_disks + "/cache" if own_disks else d + "/cache"
    args = ["--mesh", mesh, "--listen", "0.0.0.0:0", "--allow-insecure", "--cache",
            cache] + CHUNK + c.advertise
    label = f"{len(hosts)} hosts x {per_host}" + (", a cache on each host's disk" if own_disks
                                                  else "")
    starts = ["first start", "restart"]
    if own_disks:
        starts.append("restart without the last host")
    for start in starts:
        ranks = np - per_host if start == "restart without the last host" else np
        launcher = mpirun + ["-np", str(ranks)]
        log_path = f"{d}/cluster_{start.replace(' ', '_')}.log"
        with Server(launcher, args, hosts[0], log_path, d + "/cluster.pid") as server:
            serving = [line for line in read(log_path).splitlines() if "serving " in line]
            log(f"{label}, {start}: {serving[0].strip() if serving else '?'}")
            check(f"on {ranks} ranks" in read(log_path), f"{label}: not serving on {ranks} ranks",
                  read(log_path))
            placed = ranks_by_host()
            expected = [per_host] * (ranks // per_host) + [0] * (len(hosts) - ranks // per_host)
            check([len(placed[h]) for h in hosts] == expected,
                  f"{label}: expected {expected} mortard on the hosts, found {placed}")
            text = read(log_path)
            rebuilt = "partitioning again" in text
            loaded = "(cache " + cache + ")" in text and not rebuilt
            check(loaded == (start == "restart"),
                  f"{label}, {start}: the chunks were {'' if loaded else 'not '}read from the "
                  "cache", text)
            if start == "restart without the last host":
                # Its chunks were on the lost host's disk: the hosts left partition again.
                check(rebuilt and "cache    wrote" in text,
                      f"{label}, {start}: the cache was not rebuilt", text)
            gateways = json.loads(query(server.address, ["info"]))["gateways"]
            serving_hosts = sorted({h for h in hosts[:ranks // per_host]})
            check(sorted(g.rsplit(":", 1)[0] for g in gateways) == serving_hosts,
                  f"{label}: SceneInfo.gateways {gateways}, not one on each of {serving_hosts}")
            # Every gateway on the first start; the last one on a restart.
            asked = gateways if start == "first start" else gateways[-1:]
            for g, address in enumerate(asked):
                ask(address, qs, f"{d}/{start.replace(' ', '_')}_{g}",
                    f"{label}, {start}, gateway {address}")
            code = server.stop()
            check(code == 0, f"{label}: mpirun exited {code} after SIGTERM", read(log_path))
        if own_disks and start == "first start":
            check_own_disks(hosts)
        for g, address in enumerate(asked):
            compare(d + "/np1", f"{d}/{start.replace(' ', '_')}_{g}",
                    f"{label}, {start}, gateway {address}")
    run(["rm", "-rf", d])


if __name__ == "__main__":
    main(test)
