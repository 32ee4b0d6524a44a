"""A host whose network dies mid-stream ends the job quickly, naming the host, and the Slurm
script's restart loop starts it again on the hosts left, from the cache.

Run by CTest as `cluster.sh --hosts 3 --rate 5mbit -- python3 cluster_host_lost_test.py` (the
rate makes a stream of 200 000 rays last long enough to cut a host's link in the middle of it).
deploy/slurm/mortard.sbatch runs under plain bash as the supervisor, given the cluster's
hostfile and mpirun options; mortard serves on the 3 hosts, rank 0 on the first, its chunk cache
on storage they share. A client streams rays to rank 0; once answers flow, the last host's link
is set down, its processes left running, as when a switch port or a cable fails. MPI over TCP
would wait minutes; mortard's heartbeat (--peer-timeout, 5 s) must:
  - give the client UNAVAILABLE within 10 s of the cut (mortar-query exits 3, no output file);
  - end every rank of the job, on every host, within 30 s, the log naming the lost host;
and the script must start the job again on the 2 hosts left, reading the chunk cache, answering
as before the cut, and stop it gracefully on SIGTERM."""

import os
import signal
import subprocess
import time

from cluster_test_util import (BIN_DIR, check, cluster, log, main, namespace_of, query,
                               ranks_by_host, read, run, wait_for, workdir)
from cluster_serve_test import write_rays

SOURCE_DIR = os.environ["MORTAR_SOURCE_DIR"]


def test():
    _, hosts = cluster()
    d = workdir()
    mesh = d + "/land.mesh"
    r = run([BIN_DIR + "/mortar-mesh", "generate", "-o", mesh, "--grid", "60", "--tiles", "2x2",
             "--vegetation", "0.5", "--seed", "7"])
    check(r.returncode == 0, "mortar-mesh generate failed", r.stdout)
    write_rays(d + "/flat.csv", 200000, 3, [0, 0, -4, 120, 120, 11], horizontal=True)
    write_rays(d + "/small.csv", 300, 4, [0, 0, -4, 120, 120, 11], horizontal=True)
    address_file = d + "/mortard.address"
    output = d + "/job.out"
    env = dict(os.environ, MORTAR_HOME=SOURCE_DIR, MORTAR_BIN=BIN_DIR, MORTAR_MESH=mesh,
               MORTAR_CACHE=d + "/cache", MORTAR_PORT="0", MORTAR_HOST=hosts[0],
               MORTAR_ADDRESS_FILE=address_file, MORTAR_ALLOW_INSECURE="1",
               MORTAR_HOSTFILE=os.environ["MORTAR_CLUSTER_HOSTFILE"],
               MORTAR_MPIRUN_ARGS=os.environ["MORTAR_CLUSTER_MPIRUN_ARGS"],
               MORTAR_RESTART_DELAY="1", TMPDIR=d)
    with open(output, "w") as out:
        job = subprocess.Popen(["bash", SOURCE_DIR + "/deploy/slurm/mortard.sbatch",
                                "--min-facets-per-chunk", "1500"], stdout=out,
                               stderr=subprocess.STDOUT, env=env, cwd=d,
                               start_new_session=True)
    try:
        def running():
            return job.poll() is None

        def detail():
            return read(output)[-6000:]
        address = wait_for(lambda: read(address_file).strip(), 180, "the address file",
                           alive=running, detail=detail)
        log(f"the job serves at {address}")
        query(address, ["intersect", "--rays", d + "/small.csv", "--out", d + "/before.csv"])
        old_ranks = {p for pids in ranks_by_host().values() for p in pids}
        check(len(old_ranks) == len(hosts), f"{len(old_ranks)} ranks, not {len(hosts)}",
              detail())

        hits = d + "/hits.csv"
        client = subprocess.Popen(
            [BIN_DIR + "/mortar-query", "--server", address, "--max-rays-per-message", "500",
             "intersect", "--rays", d + "/flat.csv", "--out", hits],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        time.sleep(3)
        check(client.poll() is None, "the stream ended before the cut: make it longer")
        lost = hosts[-1]
        run(["ip", "-n", namespace_of(lost), "link", "set", "eth0", "down"])
        cut = time.monotonic()
        log(f"cut the link of {lost}")
        try:
            said, _ = client.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            client.kill()
            said, _ = client.communicate()
            check(False, "the client still waited 10 s after the cut", said[-2000:])
        last = said.strip().splitlines()[-1] if said.strip() else ""
        log(f"the client exited {client.returncode} after {time.monotonic() - cut:.1f} s: {last}")
        check(client.returncode == 3, f"mortar-query exited {client.returncode}, not 3",
              said[-2000:])
        check("UNAVAILABLE" in said, "the client's error is not UNAVAILABLE", said[-2000:])
        check(not os.path.exists(hits), "mortar-query left an output file behind")

        def old_gone():
            return not any(os.path.exists(f"/proc/{p}") for p in old_ranks)
        wait_for(old_gone, 30, "every rank of the job gone", detail=detail)
        log(f"every rank of the job gone {time.monotonic() - cut:.1f} s after the cut")
        check(f"lost host mortar-h{len(hosts)}" in read(output),
              f"the log does not name the lost host mortar-h{len(hosts)}", detail())

        wait_for(lambda: "restart 1 of" in read(output), 90, "the restart", alive=running,
                 detail=detail)
        address = wait_for(lambda: read(address_file).strip(), 180, "the new address file",
                           alive=running, detail=detail)
        restarted = time.monotonic() - cut
        info = query(address, ["info"])
        check('"ranks": 2' in info, "the restart is not on 2 ranks", info[:400] + detail())
        placed = ranks_by_host()
        check(not placed[lost] and all(len(placed[h]) == 1 for h in hosts[:-1]),
              f"the restart's ranks are not one on each host left: {placed}", detail())
        tail = read(output)[read(output).rfind("restart 1 of"):]
        check("(cache " + d + "/cache)" in tail, "the restart did not read the chunk cache",
              detail())
        query(address, ["intersect", "--rays", d + "/small.csv", "--out", d + "/after.csv"])
        check(read(d + "/after.csv") == read(d + "/before.csv"),
              "the restarted job answers differently", detail())
        log(f"serving again on the 2 hosts left at {address}, {restarted:.1f} s after the cut, "
            "from the cache, with the same answers")

        os.kill(job.pid, signal.SIGTERM)
        code = job.wait(timeout=120)
        check(code == 0, f"the script exited {code} after SIGTERM", detail())
        check(not os.path.exists(address_file), "the address file outlived the job")
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGKILL)
            job.wait()
    run(["rm", "-rf", d])


if __name__ == "__main__":
    main(test)
