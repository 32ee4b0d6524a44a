"""A one-node Slurm cluster of its own for a test: munged on a private socket and key, slurmctld
and slurmd from a generated slurm.conf on free ports, all in one temporary directory and all
children of the test, in the foreground, so that they end with it. Needs root (slurmd starts
jobs as their users) and Debian's slurm-wlm and munge. Processes are tracked with
proctrack/linuxproc and tasks are not confined (task/none), so no cgroup or systemd is needed."""

import os
import re
import shutil
import socket
import subprocess

from deploy_test_util import Failure, check, free_port, log, read, run, stop_process, wait_for

# PURGED: scontrol no longer knows the job (its record outlived MinJobAge).
ENDED = ("COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "OUT_OF_MEMORY", "PURGED")
TOOLS = ("munged", "mungekey", "slurmctld", "slurmd", "sbatch", "scontrol", "scancel", "sinfo")


def missing_tools():
    return [t for t in TOOLS if shutil.which(t) is None]


class SlurmCluster:
    def __init__(self, tmp):
        self.tmp = tmp
        self.conf = os.path.join(tmp, "slurm.conf")
        self.env = {**os.environ, "SLURM_CONF": self.conf}
        self.procs = []
        self.jobs = []
        # The node is this host by its own name, as slurmd and Open MPI see it; reached at
        # 127.0.0.1 whether or not that name resolves.
        self.node = socket.gethostname().split(".")[0]

    def logs(self):
        text = ""
        for name in ("munged.log", "slurmctld.log", "slurmd.log"):
            text += f"--- {name} (tail) ---\n" + read(os.path.join(self.tmp, name))[-4000:]
        return text

    def _daemon(self, argv):
        log("starting " + " ".join(argv))
        proc = subprocess.Popen(argv, env=self.env, stdin=subprocess.DEVNULL,
                                stdout=open(os.path.join(self.tmp, argv[0] + ".out"), "w"),
                                stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(proc)
        return proc

    def start(self):
        munge_dir = os.path.join(self.tmp, "munge")
        os.makedirs(munge_dir, mode=0o711)  # munged wants others to be able to reach its socket
        key = os.path.join(munge_dir, "munge.key")
        r = run(["mungekey", "--create", "--keyfile", key], timeout_s=30)
        check(r.returncode == 0, "mungekey failed", r.stdout)
        self.socket = os.path.join(munge_dir, "munge.socket")
        munged = self._daemon(["munged", "--foreground", "--force", "--socket", self.socket,
                               "--key-file", key,
                               "--log-file", os.path.join(self.tmp, "munged.log"),
                               "--pid-file", os.path.join(munge_dir, "munged.pid"),
                               "--seed-file", os.path.join(munge_dir, "munged.seed")])
        wait_for(lambda: os.path.exists(self.socket), 30, "munged's socket",
                 alive=lambda: munged.poll() is None, detail=self.logs)

        for d in ("ctld", "slurmd"):
            os.makedirs(os.path.join(self.tmp, d))
        with open(self.conf, "w") as f:
            f.write(self._conf())
        ctld = self._daemon(["slurmctld", "-D", "-f", self.conf])
        wait_for(lambda: "UP" in run(["scontrol", "ping"], timeout_s=30, env=self.env).stdout,
                 60, "slurmctld answering", alive=lambda: ctld.poll() is None, detail=self.logs)
        slurmd = self._daemon(["slurmd", "-D", "-f", self.conf])
        wait_for(lambda: self.node_state().startswith("idle"), 60, "the node idle",
                 alive=lambda: slurmd.poll() is None, detail=self.logs)
        log(f"Slurm cluster up: node {self.node}, {os.cpu_count()} CPUs")

    def _conf(self):
        t = self.tmp
        return f"""ClusterName=mortartest
SlurmctldHost={self.node}(127.0.0.1)
SlurmctldPort={free_port()}
SlurmdPort={free_port()}
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={self.socket}
StateSaveLocation={t}/ctld
SlurmdSpoolDir={t}/slurmd
SlurmctldPidFile={t}/slurmctld.pid
SlurmdPidFile={t}/slurmd.pid
SlurmctldLogFile={t}/slurmctld.log
SlurmdLogFile={t}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
KillWait=5
NodeName={self.node} NodeAddr=127.0.0.1 CPUs={os.cpu_count()} State=UNKNOWN
PartitionName=test Nodes={self.node} Default=YES MaxTime=INFINITE State=UP
"""

    def node_state(self):
        return run(["sinfo", "-h", "-N", "-o", "%T"], timeout_s=30, env=self.env).stdout.strip()

    def sbatch(self, argv, cwd, env):
        r = run(["sbatch", "--parsable", *argv], timeout_s=60, cwd=cwd,
                env={**self.env, **env})
        check(r.returncode == 0, "sbatch failed", r.stdout + self.logs())
        job = r.stdout.strip().split(";")[0]
        self.jobs.append(job)
        log(f"submitted job {job}: sbatch {' '.join(argv)}")
        return job

    def job(self, job):
        """The job's fields from scontrol, e.g. JobState, ExitCode, NodeList."""
        out = run(["scontrol", "show", "job", "-o", job], timeout_s=30, env=self.env).stdout
        return dict(re.findall(r"(\w+)=(\S*)", out)) or {"JobState": "PURGED"}

    def wait_job_end(self, job, timeout_s):
        def ended():
            fields = self.job(job)
            return fields if fields.get("JobState") in ENDED else None

        return wait_for(ended, timeout_s, f"job {job} ending", detail=self.logs)

    def scancel(self, *argv):
        r = run(["scancel", *argv], timeout_s=30, env=self.env)
        check(r.returncode == 0, "scancel " + " ".join(argv) + " failed", r.stdout)

    def stop(self):
        """Kills any job still running, then the daemons, newest first."""
        for job in self.jobs:
            try:
                if self.job(job).get("JobState") not in ENDED:
                    run(["scancel", job], timeout_s=30, env=self.env)
                    self.wait_job_end(job, 30)
            except Failure as e:
                log(f"cleaning up job {job}: {e}")
        for proc in reversed(self.procs):
            stop_process(proc)
