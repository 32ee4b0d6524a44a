"""deploy/slurm/mortard.sbatch for real: on a one-node Slurm cluster this test starts itself,
sbatch runs the script on a small mesh at 2 ranks; it must write the address file in the submit
directory once the service answers there, and `scancel --batch --signal=TERM` must stop it
gracefully (job COMPLETED, exit 0, address file gone). The service is reached over TLS with a
bearer token (certificates made by openssl now), as the script listens on 0.0.0.0. In the first
job a rank is killed (SIGKILL): the script starts the job again from the cache and serves the same
answer at a new address. A second job at 1 rank must reload the scene from the chunk cache the
first one wrote. Skips, saying why, where the script cannot get a
cluster: not root, or slurm-wlm / munge not installed (deploy/install-deps.sh --tests installs them)."""

import os
import socket
import tempfile

import signal

from deploy_test_util import (BIN_DIR, SOURCE_DIR, check, generate_mesh, log, main, make_tls,
                              query_hits_terrain, query_info, read, run, skip, wait_for)
from slurm_cluster import SlurmCluster, missing_tools

SCRIPT = SOURCE_DIR + "/deploy/slurm/mortard.sbatch"


def mortard_pids(mesh):
    """The mortard ranks serving `mesh` (mpirun's command line names mortard too: not it)."""
    r = run(["pgrep", "-f", "-x", f".*/mortard .*--mesh {mesh}.*"], timeout_s=10)
    pids = [int(p) for p in r.stdout.split()]
    return [p for p in pids if "mpirun" not in read(f"/proc/{p}/cmdline").split("\0")[0]]


def serve_and_stop(cluster, tmp, ntasks, settings, tls, kill_a_rank=False):
    """One job: submitted from tmp, served, stopped the graceful way; returns its output. With
    kill_a_rank, a rank is killed first and the job must come back by itself."""
    address_file = os.path.join(tmp, "mortard.address")  # the script's default place
    job = cluster.sbatch(["--nodes=1", f"--ntasks-per-node={ntasks}", SCRIPT,
                          "--min-facets-per-chunk", "500"], cwd=tmp, env=settings)
    output = os.path.join(tmp, f"mortard-{job}.out")  # the script's #SBATCH --output

    def detail():
        return f"--- job {job} output ---\n{read(output)}\n{cluster.job(job)}\n" + cluster.logs()

    def running():
        return cluster.job(job).get("JobState") in ("PENDING", "RUNNING")

    address = wait_for(lambda: read(address_file).strip(), 180, "the address file",
                       alive=running, detail=detail)
    log(f"job {job} serves at {address}")
    info = query_info(address, tls=tls)
    check(info["ranks"] == ntasks, f"SceneInfo says {info['ranks']} ranks", detail())
    answer = query_hits_terrain(address, tls=tls)
    if kill_a_rank:
        pids = mortard_pids(settings["MORTAR_MESH"])
        check(len(pids) == ntasks, f"{len(pids)} mortard processes, {ntasks} expected", detail())
        os.kill(max(pids), signal.SIGKILL)
        log(f"job {job}: killed mortard pid {max(pids)} (SIGKILL)")
        wait_for(lambda: "restart 1 of" in read(output), 60, "the restart", alive=running,
                 detail=detail)
        address = wait_for(lambda: read(address_file).strip(), 180, "the new address file",
                           alive=running, detail=detail)
        log(f"job {job} serves again at {address}")
        again = query_hits_terrain(address, tls=tls)
        check(again == answer, f"after the restart: {again!r}, before: {answer!r}", detail())

    cluster.scancel("--batch", "--signal=TERM", job)
    fields = cluster.wait_job_end(job, 120)
    check(fields["JobState"] == "COMPLETED" and fields["ExitCode"] == "0:0",
          f"job {job} ended {fields['JobState']}, exit {fields['ExitCode']}", detail())
    text = read(output)
    check("SIGTERM received" in text and "mpirun exited with status 0" in text,
          "no graceful stop in the job's output", detail())
    check(not os.path.exists(address_file), "the address file outlived the job", detail())
    log(f"job {job}: stopped by scancel --batch --signal=TERM, COMPLETED with exit 0")
    return text


def test():
    r = run(["bash", "-n", SCRIPT], timeout_s=30)
    check(r.returncode == 0, "bash -n " + SCRIPT, r.stdout)
    if os.geteuid() != 0:
        skip("a Slurm cluster of the test's own needs root (slurmd starts the jobs)")
    missing = missing_tools()
    if missing:
        skip("not installed: " + ", ".join(missing) + " (Debian: slurm-wlm munge)")

    with tempfile.TemporaryDirectory(prefix="mortar-slurm-") as tmp:
        os.chmod(tmp, 0o755)  # munged checks that the path to its socket is reachable
        mesh, cache = os.path.join(tmp, "small.mesh"), os.path.join(tmp, "cache")
        generate_mesh(mesh)
        tls = make_tls(tmp)
        settings = {"MORTAR_HOME": SOURCE_DIR, "MORTAR_BIN": BIN_DIR, "MORTAR_MESH": mesh,
                    "MORTAR_CACHE": cache, "MORTAR_PORT": "0", "MORTAR_TLS_CERT": tls["cert"],
                    "MORTAR_TLS_KEY": tls["key"], "MORTAR_TOKEN_FILE": tls["tokens"],
                    "MORTAR_RESTART_DELAY": "1"}
        try:
            socket.gethostbyname(socket.gethostname())
        except OSError:
            # The script writes this host's name for clients; here it does not resolve.
            settings["MORTAR_ADVERTISE_HOST"] = "127.0.0.1"
        cluster = SlurmCluster(tmp)
        try:
            cluster.start()
            first = serve_and_stop(cluster, tmp, 2, settings, tls, kill_a_rank=True)
            check("cache    wrote" in first, "the first job wrote no cache", first)
            second = serve_and_stop(cluster, tmp, 1, settings, tls)
            check(f"(cache {cache})" in second and "partitioning again" not in second,
                  "the second job did not reuse the cache", second)
            log("second job: scene loaded from the cache")
        finally:
            cluster.stop()


main(test)
