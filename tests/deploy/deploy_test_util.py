"""What the deploy tests share: paths from CTest's environment, a skip that CTest reports as
skipped, bounded waits, small meshes, mortar-query, and killing a job's whole process tree.

These tests drive deploy/ the way systemd and Slurm run it (a shell script, a unit's command
lines), which tests/server/server_process.h cannot start; every wait here has a timeout and every
process a test starts is killed on the way out, pass or fail."""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

SOURCE_DIR = os.environ["MORTAR_SOURCE_DIR"]
BIN_DIR = os.environ["MORTAR_BIN_DIR"]
SKIP = 77  # the tests' SKIP_RETURN_CODE in tests/deploy/CMakeLists.txt

LISTENING = re.compile(r"mortard: listening on (\S+:\d+)")


class Failure(Exception):
    pass


def skip(why):
    print("SKIP: " + why, flush=True)
    sys.exit(SKIP)


def check(condition, what, detail=""):
    if not condition:
        raise Failure(what + ("\n" + detail if detail else ""))


def log(message):
    print("[deploy test] " + message, flush=True)


def read(path):
    try:
        with open(path, errors="replace") as f:
            return f.read()
    except FileNotFoundError:
        return ""


def wait_for(predicate, timeout_s, what, alive=None, detail=lambda: ""):
    """Polls predicate() until it returns something true; fails after timeout_s, or as soon as
    alive() says the process that should make it true is gone."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if alive is not None and not alive():
            raise Failure(what + ": the process ended first\n" + detail())
        if time.monotonic() > deadline:
            raise Failure(f"{what}: not after {timeout_s} s\n" + detail())
        time.sleep(0.1)


def run(argv, timeout_s=120, **kwargs):
    """Runs a command to completion with stdout and stderr together."""
    try:
        return subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              timeout=timeout_s, **kwargs)
    except subprocess.TimeoutExpired as e:
        raise Failure(f"{argv[0]} still running after {timeout_s} s:\n{e.output}")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def generate_mesh(path):
    """A 1800-facet terrain on [0, 30]² (the server tests' small landscape)."""
    r = run([BIN_DIR + "/mortar-mesh", "generate", "-o", path, "--grid", "30", "--seed", "21"])
    check(r.returncode == 0, "mortar-mesh generate failed", r.stdout)


def make_tls(directory):
    """A CA and a server certificate for localhost and 127.0.0.1 (made now, never committed), and
    a token file: the files mortard and mortar-query take, as a dict."""
    files = {k: os.path.join(directory, n) for k, n in (
        ("ca", "ca.pem"), ("ca_key", "ca.key"), ("cert", "server.pem"), ("key", "server.key"),
        ("csr", "server.csr"), ("ext", "san.ext"), ("tokens", "tokens"))}
    with open(files["ext"], "w") as f:
        f.write("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    with open(files["tokens"], "w") as f:
        f.write("# the deploy tests\n" + os.urandom(20).hex() + "\n")
    for argv in (["req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj",
                  "/CN=deploy test CA", "-keyout", files["ca_key"], "-out", files["ca"]],
                 ["req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=localhost", "-keyout",
                  files["key"], "-out", files["csr"]],
                 ["x509", "-req", "-in", files["csr"], "-CA", files["ca"], "-CAkey",
                  files["ca_key"], "-CAcreateserial", "-days", "2", "-extfile", files["ext"],
                  "-out", files["cert"]]):
        r = run(["openssl"] + argv, timeout_s=60)
        check(r.returncode == 0, "openssl " + argv[0] + " failed", r.stdout)
    return files


def tls_query_args(tls):
    """mortar-query's flags for a server made with make_tls's files."""
    if tls is None:
        return []
    return ["--tls-ca", tls["ca"], "--tls-server-name", "localhost", "--token-file",
            tls["tokens"]]


def query_info(address, wait_s=60, tls=None):
    """The server's SceneInfo, once it reports SERVING."""
    r = run([BIN_DIR + "/mortar-query", "--server", address, "--wait", str(wait_s)] +
            tls_query_args(tls) + ["info"], timeout_s=wait_s + 30)
    check(r.returncode == 0, f"mortar-query info on {address} failed", r.stdout)
    return json.loads(r.stdout)


def query_hits_terrain(address, tls=None):
    """One ray straight down onto the middle of the small mesh hits it; its answer line."""
    r = run([BIN_DIR + "/mortar-query", "--server", address] + tls_query_args(tls) +
            ["intersect", "--ray", "15,15,1000,0,0,-1"], timeout_s=60)
    check(r.returncode == 0 and r.stdout.startswith("hit"), f"no hit from {address}", r.stdout)
    return r.stdout


def children(pid):
    pids = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            pids += [int(p) for p in read(f"/proc/{pid}/task/{task}/children").split()]
    except FileNotFoundError:
        pass
    return pids


def kill_tree(pid):
    """SIGKILL to a process and all its descendants (the ranks have process groups of their
    own, so killing mpirun's group would miss them); children first, so none is orphaned."""
    for child in children(pid):
        kill_tree(child)
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def stop_process(proc, timeout_s=10):
    """SIGTERM, then SIGKILL to the tree after timeout_s; reaps it."""
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        kill_tree(proc.pid)
        proc.wait()


def main(test):
    """Runs test(), printing the failure; exit 0 on success, 1 on failure, 77 on skip."""
    try:
        test()
    except Failure as e:
        print("FAILED: " + str(e), flush=True)
        sys.exit(1)
    print("PASSED", flush=True)
