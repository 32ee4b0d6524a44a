"""The host of rank 0, the one clients talk to, dies mid-stream: the client says so within 10 s,
and every rank ends within 30 s.

Run by CTest as `cluster.sh --hosts 3 --rate 5mbit -- python3 cluster_gateway_lost_test.py`.
mortard serves on the 3 hosts; a client streams rays to rank 0 on the first; once answers flow,
that host's link is set down, its processes left running. Nothing can tell the client: its
connection goes silent. The client's own keepalive (a ping every 4 s, 3 s for the answer, also
while its messages cannot be sent) must end the call UNAVAILABLE within 10 s of the cut, and the
ranks' heartbeat must end every rank, the cut one included, within 30 s."""

import os
import time

from cluster_test_util import (Server, cluster, cut_mid_stream, landscape, log, main,
                               ranks_by_host, read, run, wait_for, workdir)
from cluster_serve_test import write_rays


def test():
    c = cluster()
    mpirun, hosts = c.mpirun, c.hosts
    d = workdir()
    mesh, _ = landscape(d, materials=False)
    write_rays(d + "/flat.csv", 200000, 3, [0, 0, -4, 120, 120, 11], horizontal=True)
    log_path = d + "/cluster.log"
    with Server(mpirun + ["-np", str(len(hosts))],
                ["--mesh", mesh, "--listen", "0.0.0.0:0", "--allow-insecure",
                 "--min-facets-per-chunk", "1500"], hosts[0], log_path,
                d + "/cluster.pid") as server:
        ranks = {p for pids in ranks_by_host().values() for p in pids}
        cut, _ = cut_mid_stream(server.address, d + "/flat.csv", hosts[0],
                                lambda: read(log_path))
        wait_for(lambda: not any(os.path.exists(f"/proc/{p}") for p in ranks), 30,
                 "every rank gone", detail=lambda: read(log_path))
        log(f"every rank gone {time.monotonic() - cut:.1f} s after the cut")
    run(["rm", "-rf", d])


if __name__ == "__main__":
    main(test)
