"""mortar-partition on the simulated cluster writes the chunk directory one host does, bit for bit.

Run by CTest as `cluster.sh --hosts H --ranks-per-host R -- python3 cluster_partition_test.py`:
the same landscape (plants and materials) partitioned by H x R ranks on the hosts, whose facets
cross the bridge in the exchange rounds (kept small, so there are many), and on this host alone
by as many ranks and by one. The cluster's directory must equal the one-host run's of as many
ranks in every file (the manifest less its timings and peak RSS), and np 1's in every chunk file
(the manifest names the rank that wrote each chunk, which depends on the rank count), and
mortar-partition --verify must accept it. Where ../shared/tools/check_chunks.py exists, it checks
the cluster's directory too."""

import json
import os

from cluster_test_util import BIN_DIR, check, cluster, landscape, log, main, run, workdir

CHUNK = ["--min-facets-per-chunk", "1500", "--max-exchange-bytes", "256KiB"]


def partition(launcher, mesh, out):
    r = run(launcher + [BIN_DIR + "/mortar-partition", "--mesh", mesh, "--out", out] + CHUNK,
            timeout_s=300)
    check(r.returncode == 0, f"mortar-partition under {' '.join(launcher[:3])} failed", r.stdout)


def files(directory):
    return sorted(os.listdir(directory))


def contents(path, name):
    """A file's bytes; for the manifest, its JSON less what a run measures (timings, RSS)."""
    with open(path, "rb") as f:
        data = f.read()
    if name != "manifest.json":
        return data
    manifest = json.loads(data)
    for key in ("timings_s", "peak_rss_bytes_per_rank"):
        check(key in manifest, f"the manifest has no {key}")
        del manifest[key]
    return manifest


def test():
    c = cluster()
    mpirun, hosts, per_host, np = c.mpirun, c.hosts, c.per_host, c.np
    d = workdir()
    mesh, _ = landscape(d)
    local = [os.environ.get("MORTAR_MPIEXEC", "mpirun"), "--oversubscribe", "--bind-to", "none",
             "-np"]
    partition(local + ["1"], mesh, d + "/np1")
    partition(local + [str(np)], mesh, d + "/one_host")
    partition(mpirun + ["-np", str(np)], mesh, d + "/cluster")
    label = f"{len(hosts)} hosts x {per_host}"
    for reference, what in (("one_host", f"one host at np {np}"), ("np1", "np 1")):
        a, b = files(f"{d}/{reference}"), files(d + "/cluster")
        check(a == b, f"{label} and {what} wrote different files", f"{what}: {a}\ncluster: {b}")
        if reference == "np1":
            a.remove("manifest.json")
        differing = [n for n in a if contents(f"{d}/{reference}/{n}", n) !=
                     contents(f"{d}/cluster/{n}", n)]
        check(not differing, f"{label}: files differ from {what}'s: {', '.join(differing)}")
        log(f"{label}: all {len(a)} {'chunk ' if reference == 'np1' else ''}files equal {what}'s")
    r = run([BIN_DIR + "/mortar-partition", "--mesh", mesh, "--verify", d + "/cluster"])
    check(r.returncode == 0, "mortar-partition --verify refused the cluster's directory",
          r.stdout)
    shared = os.environ.get("MORTAR_SHARED_DIR", "")
    checker = os.path.join(shared, "tools", "check_chunks.py") if shared else ""
    if checker and os.path.exists(checker):
        r = run([os.environ.get("MORTAR_PYTHON", "/usr/bin/python3"), checker, mesh,
                 d + "/cluster"], timeout_s=300)
        check(r.returncode == 0, "check_chunks.py refused the cluster's directory", r.stdout)
        log("check_chunks.py accepts it")
    else:
        log("check_chunks.py not checked: ../shared/tools is not here")
    run(["rm", "-rf", d])


if __name__ == "__main__":
    main(test)
