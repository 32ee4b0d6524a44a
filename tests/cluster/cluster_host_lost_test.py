"""A host whose network dies mid-stream ends the job quickly, naming the host, and the
supervisor's restart loop starts it again on the hosts left, from the cache.

Run by CTest as `cluster.sh --hosts 3 --rate 5mbit -- python3 cluster_host_lost_test.py
slurm|systemd` (the rate makes a stream of 200 000 rays last long enough to cut a host's link in
the middle of it). The supervisor is the real one, given the cluster's hostfile and mpirun
options: deploy/slurm/mortard.sbatch under plain bash, or mortard.service's ExecStart
(deploy/systemd/mortard-run.sh, with the unit's environment) in a loop that restarts it on
failure as Restart=on-failure does. mortard serves on the 3 hosts, rank 0 on the first, its
chunk cache on storage they share. A client streams rays to rank 0; once answers flow, the last
host's link is set down, its processes left running, as when a switch port or a cable fails.
MPI over TCP would wait minutes; mortard's heartbeat (--peer-timeout, 5 s) must:
  - give the client UNAVAILABLE naming the host within 10 s of the cut (mortar-query exits 3,
    no output file);
  - end every rank of the job, on every host, within 30 s, the log naming the lost host;
and the supervisor must start the job again on the 2 hosts left, reading the chunk cache,
answering as before the cut, and stop it gracefully."""

import os
import re
import signal
import subprocess
import sys
import time

from cluster_test_util import (BIN_DIR, LISTENING, check, cluster, cut_mid_stream, landscape,
                               log, main, query, ranks_by_host, read, run, wait_for, workdir)
from cluster_serve_test import write_rays

SOURCE_DIR = os.environ["MORTAR_SOURCE_DIR"]
sys.path.insert(0, os.path.join(SOURCE_DIR, "tests", "deploy"))
import systemd_unit  # noqa: E402


class Supervisor:
    """What both supervisors share: their process and their output."""

    def running(self):
        return self.proc.poll() is None

    def detail(self):
        return read(self.output)[-6000:]


class SlurmScript(Supervisor):
    """deploy/slurm/mortard.sbatch as the supervisor: its address file says where it serves."""

    def __init__(self, d, mesh, hosts):
        self.address_file, self.output = d + "/mortard.address", d + "/job.out"
        # Each host's gateway by its address on the cluster's subnet: the names do not resolve.
        advertise = "{ip:" + os.environ["MORTAR_CLUSTER_SUBNET"] + "}"
        env = dict(os.environ, MORTAR_HOME=SOURCE_DIR, MORTAR_BIN=BIN_DIR, MORTAR_MESH=mesh,
                   MORTAR_CACHE=d + "/cache", MORTAR_PORT="0", MORTAR_ADVERTISE_HOST=advertise,
                   MORTAR_ADDRESS_FILE=self.address_file, MORTAR_ALLOW_INSECURE="1",
                   MORTAR_HOSTFILE=os.environ["MORTAR_CLUSTER_HOSTFILE"],
                   MORTAR_MPIRUN_ARGS=os.environ["MORTAR_CLUSTER_MPIRUN_ARGS"],
                   MORTAR_RESTART_DELAY="1", TMPDIR=d)
        with open(self.output, "w") as out:
            self.proc = subprocess.Popen(
                ["bash", SOURCE_DIR + "/deploy/slurm/mortard.sbatch", "--min-facets-per-chunk",
                 "1500"], stdout=out, stderr=subprocess.STDOUT, env=env, cwd=d,
                start_new_session=True)

    def address(self):
        return wait_for(lambda: read(self.address_file).strip(), 180, "the address file",
                        alive=self.running, detail=self.detail)

    def restarted(self):
        wait_for(lambda: "restart 1 of" in read(self.output), 90, "the restart",
                 alive=self.running, detail=self.detail)
        return self.address()

    def stop(self):
        os.kill(self.proc.pid, signal.SIGTERM)  # scancel --batch --signal=TERM
        code = self.proc.wait(timeout=120)
        check(code == 0, f"the script exited {code} after SIGTERM", self.detail())
        check(not os.path.exists(self.address_file), "the address file outlived the job")


class SystemdUnit(Supervisor):
    """mortard.service's ExecStart in a loop that starts it again when it fails, as
    Restart=on-failure does (RestartSec from the unit), in a runtime directory kept over the
    restarts (RuntimeDirectoryPreserve=restart); where it serves is in mortard-run.sh's log."""

    def __init__(self, d, mesh, hosts):
        self.host, self.output = hosts[0], d + "/unit.out"
        etc, runtime = d + "/etc", d + "/run"
        os.makedirs(etc)
        with open(etc + "/mortar.toml", "w") as f:
            f.write(f'mesh = "{mesh}"\ncache = "{d}/cache"\nlisten = "0.0.0.0:0"\n'
                    'allow-insecure = true\nmin-facets-per-chunk = 1500\n')
        with open(etc + "/mortard.env", "w") as f:
            f.write(f"MORTAR_BIN={BIN_DIR}\n"
                    f"MORTAR_HOSTFILE={os.environ['MORTAR_CLUSTER_HOSTFILE']}\n")
        service = systemd_unit.parse(systemd_unit.installed_text(etc))["Service"]
        check(systemd_unit.values(service, "Restart") == ["on-failure"], "Restart=on-failure")
        check(systemd_unit.values(service, "RuntimeDirectoryPreserve") == ["restart"],
              "RuntimeDirectoryPreserve=restart")
        env = systemd_unit.environment(service)
        # Open MPI's options for the simulated hosts, in place of the unit's --bind-to none.
        env["MORTAR_MPIRUN_ARGS"] = os.environ["MORTAR_CLUSTER_MPIRUN_ARGS"]
        for name in systemd_unit.values(service, "RuntimeDirectory"):
            os.makedirs(os.path.join(runtime, name), exist_ok=True)
        self.log_path = runtime + "/mortar/mortard.log"
        self.pid_file = runtime + "/mortar/mortard.pid"
        argv = systemd_unit.command(systemd_unit.values(service, "ExecStart")[0], env, runtime)
        delay = systemd_unit.values(service, "RestartSec")[0]
        loop = f'until "$@"; do echo "systemd: restarting in {delay} s"; sleep {delay}; done'
        with open(self.output, "w") as out:
            self.proc = subprocess.Popen(["bash", "-c", loop, "restart-loop"] + argv,
                                         env={**os.environ, **env}, stdout=out,
                                         stderr=subprocess.STDOUT, start_new_session=True)

    def address(self):
        def serving():
            text = read(self.log_path)
            m = LISTENING.search(text)
            return m and "serving " in text and f"{self.host}:{m.group(2)}"
        return wait_for(serving, 180, "serving", alive=self.running, detail=self.detail)

    def restarted(self):
        wait_for(lambda: "leaving out the lost" in read(self.output), 90, "the restart",
                 alive=self.running, detail=self.detail)
        return self.address()

    def stop(self):
        rank0 = int(read(self.pid_file))
        os.kill(rank0, signal.SIGTERM)  # what ExecStop's helper does
        code = self.proc.wait(timeout=120)
        check(code == 0, f"the unit's loop exited {code} after SIGTERM to rank 0", self.detail())


def test():
    supervisor = sys.argv[1] if len(sys.argv) > 1 else ""
    check(supervisor in ("slurm", "systemd"), f"give slurm or systemd, not '{supervisor}'")
    hosts = cluster().hosts
    d = workdir()
    mesh, _ = landscape(d, materials=False)
    write_rays(d + "/flat.csv", 200000, 3, [0, 0, -4, 120, 120, 11], horizontal=True)
    write_rays(d + "/small.csv", 300, 4, [0, 0, -4, 120, 120, 11], horizontal=True)
    job = (SlurmScript if supervisor == "slurm" else SystemdUnit)(d, mesh, hosts)
    try:
        address = job.address()
        log(f"{supervisor}: the job serves at {address}")
        query(address, ["intersect", "--rays", d + "/small.csv", "--out", d + "/before.csv"])
        old_ranks = {p for pids in ranks_by_host().values() for p in pids}
        check(len(old_ranks) == len(hosts), f"{len(old_ranks)} ranks, not {len(hosts)}",
              job.detail())

        cut, said = cut_mid_stream(address, d + "/flat.csv", hosts[-1], job.detail)
        check(f"lost host mortar-h{len(hosts)}" in said,
              "the client's error does not name the lost host", said[-2000:])
        wait_for(lambda: not any(os.path.exists(f"/proc/{p}") for p in old_ranks), 30,
                 "every rank of the job gone", detail=job.detail)
        log(f"every rank of the job gone {time.monotonic() - cut:.1f} s after the cut")
        lost = f"lost host mortar-h{len(hosts)}"
        check(lost in read(job.output), f"the log does not say {lost}", job.detail())

        address = job.restarted()
        restarted = time.monotonic() - cut
        info = query(address, ["info"])
        check(re.search(r'"ranks": 2\b', info), "the restart is not on 2 ranks",
              info[:400] + job.detail())
        placed = ranks_by_host()
        check(not placed[hosts[-1]] and all(len(placed[h]) == 1 for h in hosts[:-1]),
              f"the restart's ranks are not one on each host left: {placed}", job.detail())
        text = read(job.output)
        check(text.count(f"(cache {d}/cache)") >= 1 and
              f"(cache {d}/cache)" in text[text.rfind(lost):],
              "the restart did not read the chunk cache", job.detail())
        query(address, ["intersect", "--rays", d + "/small.csv", "--out", d + "/after.csv"])
        check(read(d + "/after.csv") == read(d + "/before.csv"),
              "the restarted job answers differently", job.detail())
        log(f"{supervisor}: serving again on the 2 hosts left at {address}, {restarted:.1f} s "
            "after the cut, from the cache, with the same answers")
        job.stop()
        log(f"{supervisor}: stopped gracefully")
    finally:
        if job.running():
            os.killpg(job.proc.pid, signal.SIGKILL)
            job.proc.wait()
    run(["rm", "-rf", d])


if __name__ == "__main__":
    main(test)
