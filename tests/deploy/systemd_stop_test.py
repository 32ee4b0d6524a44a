"""mortard.service's life without systemd: its ExecStart (expanded as systemd expands it, with
its defaults and an EnvironmentFile) starts a real job on a small mesh, its ExecStop helper stops
it gracefully (mpirun exits 0, the pid file is gone), and the next start reloads the scene from
the chunk cache the config names, as a restart would; a third start shows that the helper also
stops the job when the pid file is missing."""

import os
import re
import subprocess
import tempfile

import systemd_unit
from deploy_test_util import (BIN_DIR, LISTENING, SOURCE_DIR, Failure, check, children,
                              generate_mesh, kill_tree, log, main, query_hits_terrain,
                              query_info, read, wait_for)


def write_config(path, mesh, cache):
    """deploy/mortar.toml with this test's mesh, cache and a free port; everything else as
    shipped."""
    text = read(SOURCE_DIR + "/deploy/mortar.toml")
    for key, value in (("mesh", mesh), ("cache", cache), ("listen", "127.0.0.1:0")):
        text, n = re.subn(rf"^{key} = .*$", f'{key} = "{value}"', text, flags=re.M)
        check(n == 1, f"deploy/mortar.toml has no '{key} =' line")
    text = re.sub(r"^min-facets-per-chunk = .*$", "min-facets-per-chunk = 500", text, flags=re.M)
    with open(path, "w") as f:
        f.write(text)


def descendants(pid):
    """The processes under `pid` (mortard-run.sh, then mpirun, then the ranks)."""
    found = []
    for child in children(pid):
        found += [child] + descendants(child)
    return found


class Service:
    """One start of the unit's ExecStart, as systemd's main process."""

    def __init__(self, service, env, runtime_dir, log_path):
        self.service, self.env, self.runtime_dir = service, env, runtime_dir
        self.log_path = log_path
        # systemd creates RuntimeDirectory= before ExecStart.
        for name in systemd_unit.values(service, "RuntimeDirectory"):
            os.makedirs(os.path.join(runtime_dir, name), exist_ok=True)
        self.pid_file = os.path.join(runtime_dir, "mortar", "mortard.pid")
        argv = systemd_unit.command(systemd_unit.values(service, "ExecStart")[0], env,
                                    runtime_dir)
        log("ExecStart: " + " ".join(argv))
        with open(log_path, "w") as out:
            self.proc = subprocess.Popen(argv, env={**os.environ, **env}, stdin=subprocess.DEVNULL,
                                         stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)

    def logs(self):
        return "--- service log ---\n" + read(self.log_path)

    def alive(self):
        return self.proc.poll() is None

    def wait_listening(self):
        m = wait_for(lambda: LISTENING.search(read(self.log_path)), 120, "listening line",
                     alive=self.alive, detail=self.logs)
        return m.group(1)

    def exec_stop(self):
        """Runs ExecStop as systemd does, with $MAINPID the main process (mortard-run.sh)."""
        env = {**self.env, "MAINPID": str(self.proc.pid)}
        argv = systemd_unit.command(systemd_unit.values(self.service, "ExecStop")[0], env,
                                    self.runtime_dir)
        log("ExecStop: " + " ".join(argv))
        try:
            r = subprocess.run(argv, env={**os.environ, **env}, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, timeout=120)
        except subprocess.TimeoutExpired as e:
            raise Failure(f"ExecStop still running after 120 s: {e.output}")
        check(r.returncode == 0, f"ExecStop exited {r.returncode}", r.stdout + self.logs())
        # The helper returned only once the main process had exited; this just reaps it.
        try:
            status = self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            raise Failure("mpirun still running after ExecStop returned\n" + self.logs())
        check(status == 0, f"mpirun exited {status} after ExecStop", self.logs())
        check(not os.path.exists(self.pid_file), "the pid file is still there", self.logs())
        check("SIGTERM received" in read(self.log_path), "no graceful stop in the log",
              self.logs())

    def kill(self):
        if self.alive():
            kill_tree(self.proc.pid)
            self.proc.wait()


def test():
    with tempfile.TemporaryDirectory(prefix="mortar-systemd-") as tmp:
        etc, runtime_dir = os.path.join(tmp, "etc"), os.path.join(tmp, "run")
        os.makedirs(etc)
        mesh, cache = os.path.join(tmp, "small.mesh"), os.path.join(tmp, "cache")
        generate_mesh(mesh)
        write_config(os.path.join(etc, "mortar.toml"), mesh, cache)
        # What a site puts in /etc/mortar/mortard.env: here, where this build's binaries are.
        with open(os.path.join(etc, "mortard.env"), "w") as f:
            f.write(f"# test overrides\nMORTAR_BIN={BIN_DIR}\nMORTAR_STOP_TIMEOUT=60\n")

        service = systemd_unit.parse(systemd_unit.installed_text(etc))["Service"]
        env = systemd_unit.environment(service)
        check(env["MORTAR_BIN"] == BIN_DIR, "the EnvironmentFile does not override MORTAR_BIN",
              str(env))
        np = int(env["MORTAR_NP"])
        started = []

        def start(n):
            s = Service(service, env, runtime_dir, os.path.join(tmp, f"start{n}.log"))
            started.append(s)
            address = s.wait_listening()
            info = query_info(address)
            check(info["ranks"] == np and info["mesh_path"] == mesh,
                  f"SceneInfo: ranks {info['ranks']}, mesh {info['mesh_path']}", s.logs())
            query_hits_terrain(address)
            rank0 = int(read(s.pid_file))
            check(rank0 in descendants(s.proc.pid), "the pid file does not name a rank",
                  s.logs())
            return s

        try:
            first = start(1)
            check("cache    wrote" in read(first.log_path), "the first start wrote no cache",
                  first.logs())
            first.exec_stop()
            log("first start: cache written, ExecStop stopped it with status 0")

            second = start(2)
            text = read(second.log_path)
            check(f"(cache {cache})" in text and "partitioning again" not in text,
                  "the second start did not reuse the cache", second.logs())
            second.exec_stop()
            log("second start: scene loaded from the cache, ExecStop stopped it with status 0")

            third = start(3)
            os.remove(third.pid_file)
            third.exec_stop()
            log("third start: without the pid file ExecStop signalled the ranks, status 0")
        finally:
            for s in started:
                s.kill()


main(test)
