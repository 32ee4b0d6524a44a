"""The host of rank 0, the one clients talk to, dies mid-stream: the client says so within 10 s,
and every rank ends within 30 s.

Run by CTest as `cluster.sh --hosts 3 --rate 5mbit -- python3 cluster_gateway_lost_test.py`.
mortard serves on the 3 hosts; a client streams rays to rank 0 on the first; once answers flow,
that host's link is set down, its processes left running. Nothing can tell the client: its
connection goes silent. The client's own keepalive (a ping every 4 s, 3 s for the answer, also
while its messages cannot be sent) must end the call UNAVAILABLE within 10 s of the cut, and the
ranks' heartbeat must end every rank, the cut one included, within 30 s."""

import os
import subprocess
import time

from cluster_test_util import (BIN_DIR, Server, check, cluster, log, main, namespace_of,
                               ranks_by_host, read, run, wait_for, workdir)
from cluster_serve_test import write_rays


def test():
    mpirun, hosts = cluster()
    d = workdir()
    mesh = d + "/land.mesh"
    r = run([BIN_DIR + "/mortar-mesh", "generate", "-o", mesh, "--grid", "60", "--tiles", "2x2",
             "--vegetation", "0.5", "--seed", "7"])
    check(r.returncode == 0, "mortar-mesh generate failed", r.stdout)
    write_rays(d + "/flat.csv", 200000, 3, [0, 0, -4, 120, 120, 11], horizontal=True)
    log_path = d + "/cluster.log"
    with Server(mpirun + ["-np", str(len(hosts))],
                ["--mesh", mesh, "--listen", "0.0.0.0:0", "--allow-insecure",
                 "--min-facets-per-chunk", "1500"], hosts[0], log_path,
                d + "/cluster.pid") as server:
        ranks = {p for pids in ranks_by_host().values() for p in pids}
        hits = d + "/hits.csv"
        client = subprocess.Popen(
            [BIN_DIR + "/mortar-query", "--server", server.address, "--max-rays-per-message",
             "500", "intersect", "--rays", d + "/flat.csv", "--out", hits],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        time.sleep(3)
        check(client.poll() is None, "the stream ended before the cut: make it longer")
        run(["ip", "-n", namespace_of(hosts[0]), "link", "set", "eth0", "down"])
        cut = time.monotonic()
        log(f"cut the link of {hosts[0]}, rank 0's host")
        try:
            said, _ = client.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            client.kill()
            said, _ = client.communicate()
            check(False, "the client still waited 10 s after the cut", said[-2000:])
        last = said.strip().splitlines()[-1] if said.strip() else ""
        log(f"the client exited {client.returncode} after {time.monotonic() - cut:.1f} s: {last}")
        check(client.returncode == 3 and "UNAVAILABLE" in said,
              f"mortar-query exited {client.returncode}, not 3 with UNAVAILABLE", said[-2000:])
        check(not os.path.exists(hits), "mortar-query left an output file behind")
        wait_for(lambda: not any(os.path.exists(f"/proc/{p}") for p in ranks), 30,
                 "every rank gone", detail=lambda: read(log_path))
        log(f"every rank gone {time.monotonic() - cut:.1f} s after the cut")
    run(["rm", "-rf", d])


if __name__ == "__main__":
    main(test)
