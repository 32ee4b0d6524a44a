"""What the cluster tests share: the simulated cluster's environment (tests/cluster/cluster.sh runs
each test inside it), a mortard started on its hosts or on this one, and mortar-query.

Every test here runs as `cluster.sh --hosts H [--ranks-per-host R] -- python3 TEST`, so the
cluster exists for the test's whole life and is removed when it ends, pass or fail; each server
a test starts is stopped (and its process tree killed after a grace) on the way out."""

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "deploy"))
from deploy_test_util import (BIN_DIR, Failure, check, kill_tree, main,  # noqa: E402,F401
                              read, run, skip, wait_for)

LISTENING = re.compile(r"mortard: listening on (\S+):(\d+)")


class Cluster:
    """The simulated cluster this test runs in, as cluster.sh describes it."""

    def __init__(self):
        words = os.environ.get("MORTAR_CLUSTER_MPIRUN")
        if not words:
            skip("not inside tests/cluster/cluster.sh (MORTAR_CLUSTER_MPIRUN is unset)")
        self.mpirun = words.split()  # append -np N and the program
        self.hosts = os.environ["MORTAR_CLUSTER_HOSTS"].split()  # the hosts' addresses
        self.per_host = int(os.environ.get("MORTAR_CLUSTER_RANKS_PER_HOST", "1"))
        self.np = len(self.hosts) * self.per_host
        # What mortard advertises its gateways by: the hosts' names do not resolve here.
        self.advertise = ["--advertise-host", "{ip:" + os.environ["MORTAR_CLUSTER_SUBNET"] + "}"]


def cluster():
    return Cluster()


def log(message):
    print("[cluster test] " + message, flush=True)


def ranks_by_host():
    """{host address: the mortard processes running in its namespace}."""
    found = {}
    with open(os.environ["MORTAR_CLUSTER_DIR"] + "/hosts.map") as f:
        for line in f:
            _, namespace, _, address = line.split()[:4]
            pids = run(["ip", "netns", "pids", namespace]).stdout.split()
            found[address] = [p for p in pids if read(f"/proc/{p}/comm").strip() == "mortard"]
    return found


def namespace_of(address):
    """The network namespace of the host at `address`."""
    with open(os.environ["MORTAR_CLUSTER_DIR"] + "/hosts.map") as f:
        for line in f:
            _, namespace, _, host_address = line.split()[:4]
            if host_address == address:
                return namespace
    raise KeyError(address)


def workdir():
    """A directory every simulated host sees (they share this machine's file system)."""
    return tempfile.mkdtemp(prefix="mortar-cluster-test.")


class Server:
    """mortard under `launcher` (mpirun words, -np included), its output in `log_path`, reached
    at `host` on the port rank 0 reports; stopped by SIGTERM to rank 0, as an operator would."""

    def __init__(self, launcher, args, host, log_path, pid_path):
        self.log_path, self.pid_path = log_path, pid_path
        self.out = open(log_path, "w")
        self.proc = subprocess.Popen(launcher + [BIN_DIR + "/mortard"] + args +
                                     ["--pid-file", pid_path], stdout=self.out,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        m = wait_for(lambda: LISTENING.search(read(log_path)), 180, "mortard listening",
                     alive=lambda: self.proc.poll() is None, detail=lambda: read(log_path))
        self.address = f"{host}:{m.group(2)}"
        wait_for(lambda: "serving " in read(log_path), 180, "mortard serving",
                 alive=lambda: self.proc.poll() is None, detail=lambda: read(log_path))

    def stop(self, timeout_s=60):
        """SIGTERM to rank 0; the exit code of mpirun, once every rank has gone."""
        if self.proc.poll() is None:
            try:
                os.kill(int(read(self.pid_path).strip()), signal.SIGTERM)
            except (ValueError, ProcessLookupError):
                pass
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                kill_tree(self.proc.pid)
                self.proc.wait()
                raise Failure(f"mortard still running {timeout_s} s after SIGTERM\n" +
                              read(self.log_path))
        self.out.close()
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            kill_tree(self.proc.pid)
            self.proc.wait()
        self.out.close()


def landscape(d, materials=True):
    """A 43 136-facet landscape with plants (and materials) in directory d: (its path, bbox)."""
    mesh = d + "/land.mesh"
    r = run([BIN_DIR + "/mortar-mesh", "generate", "-o", mesh, "--grid", "60", "--tiles", "2x2",
             "--vegetation", "0.5", "--seed", "7"] + (["--materials"] if materials else []))
    check(r.returncode == 0, "mortar-mesh generate failed", r.stdout)
    r = run([BIN_DIR + "/mortar-mesh", "info", "--json", mesh])
    check(r.returncode == 0, "mortar-mesh info failed", r.stdout)
    return mesh, json.loads(r.stdout)["bbox"]


def cut_mid_stream(address, rays, host, detail=lambda: ""):
    """Streams `rays` to `address` and, once answers flow, sets the link of the host at `host`
    down; the client must then end UNAVAILABLE within 10 s, leaving no output file. Returns
    (when the cut was made, what the client printed)."""
    hits = rays + ".hits.csv"
    client = subprocess.Popen(
        [BIN_DIR + "/mortar-query", "--server", address, "--max-rays-per-message", "500",
         "intersect", "--rays", rays, "--out", hits],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(3)
    check(client.poll() is None, "the stream ended before the cut: make it longer")
    run(["ip", "-n", namespace_of(host), "link", "set", "eth0", "down"])
    cut = time.monotonic()
    log(f"cut the link of {host}")
    try:
        said, _ = client.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        client.kill()
        said, _ = client.communicate()
        check(False, "the client still waited 10 s after the cut", said[-2000:] + detail())
    last = said.strip().splitlines()[-1] if said.strip() else ""
    log(f"the client exited {client.returncode} after {time.monotonic() - cut:.1f} s: {last}")
    check(client.returncode == 3 and "UNAVAILABLE" in said,
          f"mortar-query exited {client.returncode}, not 3 with UNAVAILABLE", said[-2000:])
    check(not os.path.exists(hits), "mortar-query left an output file behind")
    return cut, said


def query(address, argv, timeout_s=300):
    """mortar-query against `address`; fails the test, with its output, unless it exits 0."""
    r = run([BIN_DIR + "/mortar-query", "--server", address, "--wait", "60"] + argv,
            timeout_s=timeout_s)
    check(r.returncode == 0, f"mortar-query {' '.join(argv)} on {address} failed", r.stdout)
    return r.stdout


def elapsed(t0):
    return f"{time.monotonic() - t0:.1f} s"
