"""`cmake --install` as a user runs it, into a fresh prefix: the tools, the client's headers
(include/mortar/ and nothing else at the top of include/), its static libraries and CMake package,
the proto files, and the systemd unit and Slurm script naming the installed paths; nothing
installed as text names the source or build tree. tests/deploy/outside_project, configured and
built against that prefix alone (find_package(Mortar), Mortar::client), then connects to a
mortard that the installed Slurm script starts (outside Slurm, which it allows) from the installed
tools and config, traces rays and checks the hits."""

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import tempfile

import systemd_unit
from deploy_test_util import (SOURCE_DIR, check, children, kill_tree, log, main, read, run,
                              wait_for)

BUILD_DIR = os.environ["MORTAR_BUILD_DIR"]
CMAKE = os.environ["MORTAR_CMAKE"]
VERSION = os.environ["MORTAR_VERSION"]
# The build's GNUInstallDirs folders (relative to the prefix, or absolute).
DIRS = {d: os.environ["MORTAR_INSTALL_" + d]
        for d in ("BINDIR", "INCLUDEDIR", "LIBDIR", "LIBEXECDIR", "DATADIR", "DOCDIR", "UNITDIR")}


def installed_files(prefix):
    return sorted(os.path.relpath(os.path.join(top, name), prefix)
                  for top, _, names in os.walk(prefix) for name in names)


def check_tree(prefix):
    """The files a user relies on are there, and the headers sit under include/mortar/ alone."""
    d = {k: os.path.join(prefix, v) for k, v in DIRS.items()}
    expected = [os.path.join(d["BINDIR"], t)
                for t in ("mortar-mesh", "mortar-partition", "mortard", "mortar-query")]
    expected += [os.path.join(d["INCLUDEDIR"], "mortar", h) for h in (
        "client/client.h", "client/facet_cursor.h", "client/ray_files.h", "common/camera.h",
        "common/hit_fields.h", "common/ray.h", "v1/mortar.pb.h", "v1/mortar.grpc.pb.h")]
    expected += [os.path.join(d["LIBDIR"], f) for f in (
        "libmortar_client.a", "libmortar_common.a", "libmortar_proto.a",
        "cmake/Mortar/MortarConfig.cmake", "cmake/Mortar/MortarConfigVersion.cmake",
        "cmake/Mortar/MortarTargets.cmake")]
    expected += [os.path.join(d["UNITDIR"], "mortard.service"),
                 os.path.join(d["LIBEXECDIR"], "mortar", "mortard-run.sh"),
                 os.path.join(d["LIBEXECDIR"], "mortar", "mortard-stop.sh"),
                 os.path.join(d["DOCDIR"], "README.md")]
    expected += [os.path.join(d["DATADIR"], "mortar", f) for f in (
        "mortar.toml", "hostfile.example", "slurm/mortard.sbatch",
        "proto/mortar/v1/mortar.proto", "proto/grpc/health/v1/health.proto")]
    missing = [os.path.relpath(p, prefix) for p in expected if not os.path.isfile(p)]
    check(not missing, "not installed: " + ", ".join(missing),
          "\n".join(installed_files(prefix)))
    for path in expected[:4] + [os.path.join(d["LIBEXECDIR"], "mortar", f)
                                for f in ("mortard-run.sh", "mortard-stop.sh")]:
        check(os.access(path, os.X_OK), f"{path} is not executable")
    top = sorted(os.listdir(d["INCLUDEDIR"]))
    check(top == ["mortar"], f"include/ holds {top}: an outside project would see those names")

    # Text must not lead back to the checkout (binaries keep __FILE__ paths, which is normal).
    for rel in installed_files(prefix):
        with open(os.path.join(prefix, rel), "rb") as f:
            data = f.read()
        if b"\0" in data:
            continue
        for tree in (BUILD_DIR, SOURCE_DIR):
            check(tree.encode() not in data, f"{rel} names {tree}")
    for rel in (os.path.join(DIRS["UNITDIR"], "mortard.service"),
                os.path.join(DIRS["DATADIR"], "mortar", "slurm", "mortard.sbatch")):
        text = read(os.path.join(prefix, rel))
        for checkout_path in ("/opt/mortar", "build/bin", "MORTAR_HOME"):
            check(checkout_path not in text.replace(prefix, "PREFIX"),
                  f"{rel} still names the checkout's {checkout_path}")


def check_systemd_unit(prefix, tmp):
    d = {k: os.path.join(prefix, v) for k, v in DIRS.items()}
    unit = os.path.join(d["UNITDIR"], "mortard.service")
    text = read(unit)
    service = systemd_unit.parse(text)["Service"]
    env = systemd_unit.environment(service)
    check(env.get("MORTAR_BIN") == d["BINDIR"], f"the unit's MORTAR_BIN is {env.get('MORTAR_BIN')}")
    start = systemd_unit.command(systemd_unit.values(service, "ExecStart")[0], env, "/run")
    check(start[0] == os.path.join(d["LIBEXECDIR"], "mortar", "mortard-run.sh"),
          "ExecStart runs the installed mortard-run.sh", " ".join(start))
    check('"$bin/mortard"' in read(start[0]), "mortard-run.sh runs $MORTAR_BIN/mortard")
    stop = systemd_unit.command(systemd_unit.values(service, "ExecStop")[0], env, "/run")
    check(stop[0] == os.path.join(d["LIBEXECDIR"], "mortar", "mortard-stop.sh"),
          "ExecStop runs the installed mortard-stop.sh", " ".join(stop))
    docs = systemd_unit.values(systemd_unit.parse(text)["Unit"], "Documentation")
    check(docs == ["file://" + os.path.join(d["DOCDIR"], "README.md")],
          f"Documentation= is {docs}")
    analyze = shutil.which("systemd-analyze")
    trivial = os.path.join(tmp, "trivial.service")
    with open(trivial, "w") as f:
        f.write("[Unit]\nDescription=trivial\n[Service]\nExecStart=/bin/true\n")
    if analyze is None or run([analyze, "verify", trivial], timeout_s=60).returncode != 0:
        log("systemd-analyze verify: not available here, not run on the installed unit")
        return
    r = run([analyze, "verify", "--man=no", unit], timeout_s=60)
    check(r.returncode == 0 and not r.stdout.strip(), "systemd-analyze verify on the installed "
          f"unit: status {r.returncode}", r.stdout)
    log("systemd-analyze verify: no complaint about the installed unit")


def check_header_staging_fails(tmp):
    """The build's header staging refuses a public header that includes one left out of the
    install (the negative control of the outside build)."""
    r = run([CMAKE, f"-DSOURCE_DIR={SOURCE_DIR}", f"-DOUT_DIR={tmp}/staged",
             "-DHEADERS=client/client.h", "-DGENERATED=mortar/v1/mortar.grpc.pb.h",
             "-P", os.path.join(SOURCE_DIR, "cmake", "stage_public_headers.cmake")])
    check(r.returncode != 0 and "client/facet_cursor.h" in r.stdout,
          "staging client.h alone did not fail naming client/facet_cursor.h", r.stdout)


def include_dirs(command):
    """The -I and -isystem folders of a compile command."""
    args, dirs = shlex.split(command), []
    for i, a in enumerate(args):
        if a in ("-I", "-isystem") and i + 1 < len(args):
            dirs.append(args[i + 1])
        elif a.startswith("-isystem") and len(a) > len("-isystem"):
            dirs.append(a[len("-isystem"):])
        elif a.startswith("-I") and len(a) > 2:
            dirs.append(a[2:])
    return [os.path.normpath(x) for x in dirs]


def build_outside_project(prefix, build):
    """Configures and builds tests/deploy/outside_project against `prefix`; returns the binary."""
    argv = [CMAKE, "-S", os.path.join(SOURCE_DIR, "tests", "deploy", "outside_project"),
            "-B", build, "-DCMAKE_BUILD_TYPE=Release", f"-DCMAKE_PREFIX_PATH={prefix}",
            "-DCMAKE_EXPORT_COMPILE_COMMANDS=ON", "-DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF"]
    if os.environ.get("MORTAR_CMAKE_GENERATOR"):
        argv += ["-G", os.environ["MORTAR_CMAKE_GENERATOR"]]
    # The build's compiler, and its sanitizer flags when it has them: the archives need them.
    if os.environ.get("MORTAR_CXX_COMPILER"):
        argv.append("-DCMAKE_CXX_COMPILER=" + os.environ["MORTAR_CXX_COMPILER"])
    if os.environ.get("MORTAR_CXX_LAUNCHER"):
        argv.append("-DCMAKE_CXX_COMPILER_LAUNCHER=" + os.environ["MORTAR_CXX_LAUNCHER"])
    if os.environ.get("MORTAR_OUTSIDE_FLAGS"):
        flags = os.environ["MORTAR_OUTSIDE_FLAGS"]
        argv += [f"-DCMAKE_CXX_FLAGS={flags}", f"-DCMAKE_EXE_LINKER_FLAGS={flags}"]
    r = run(argv, timeout_s=120)
    check(r.returncode == 0, "configuring the outside project failed", r.stdout)
    config_dir = os.path.join(prefix, DIRS["LIBDIR"], "cmake", "Mortar")
    check(f"Mortar {VERSION} from {config_dir}" in r.stdout,
          f"find_package did not find Mortar {VERSION} in {config_dir}", r.stdout)
    r = run([CMAKE, "--build", build], timeout_s=240)
    check(r.returncode == 0, "building the outside project failed", r.stdout)

    with open(os.path.join(build, "compile_commands.json")) as f:
        commands = json.load(f)
    include = os.path.normpath(os.path.join(prefix, DIRS["INCLUDEDIR"]))
    for entry in commands:
        dirs = include_dirs(entry["command"])
        check(include in dirs, f"{include} is not on the include path", entry["command"])
        for d in dirs:
            check(d == include or not d.startswith(prefix), f"{d} is on the include path",
                  entry["command"])
            check(not d.startswith((SOURCE_DIR, BUILD_DIR)), f"the build's {d} is on the "
                  "include path", entry["command"])
    binary = os.path.join(build, "outside_client")
    needed = run(["readelf", "-d", binary]).stdout
    libs = re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", needed)
    check(any("grpc" in lib for lib in libs), "outside_client loads no gRPC library", needed)
    loaded = [lib for lib in libs if any(b in lib for b in ("mpi", "embree", "tbb"))]
    check(not loaded, f"outside_client loads {loaded}")
    return binary


def mortard_exes(pid):
    """The executables of the mortard processes below `pid`."""
    exes, todo = [], [pid]
    while todo:
        p = todo.pop()
        todo += children(p)
        if read(f"/proc/{p}/comm").strip() == "mortard":
            exes.append(os.readlink(f"/proc/{p}/exe"))
    return exes


def serve_and_query(prefix, tmp, outside_client):
    """The installed sbatch script, run directly, serves a small mesh from the installed
    mortard with the installed config; the outside client's checks must pass against it."""
    d = {k: os.path.join(prefix, v) for k, v in DIRS.items()}
    mesh = os.path.join(tmp, "terrain.mesh")
    r = run([os.path.join(d["BINDIR"], "mortar-mesh"), "generate", "-o", mesh, "--grid", "30",
             "--seed", "21"])
    check(r.returncode == 0, "the installed mortar-mesh failed", r.stdout)
    address_file = os.path.join(tmp, "mortard.address")
    env = {k: v for k, v in os.environ.items()
           if k not in ("MORTAR_HOME", "MORTAR_BIN", "MORTAR_CONFIG")}
    env.update(MORTAR_MESH=mesh, MORTAR_CACHE=os.path.join(tmp, "cache"), MORTAR_PORT="0",
               MORTAR_ADVERTISE_HOST="127.0.0.1", MORTAR_ADDRESS_FILE=address_file,
               MORTAR_ALLOW_INSECURE="1", MORTAR_RESTARTS="0", TMPDIR=tmp)
    script = os.path.join(d["DATADIR"], "mortar", "slurm", "mortard.sbatch")
    output = os.path.join(tmp, "sbatch.out")
    with open(output, "w") as out:
        proc = subprocess.Popen(["bash", script, "--min-facets-per-chunk", "500"], cwd=tmp,
                                env=env, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        def detail():
            return "--- installed mortard.sbatch ---\n" + read(output)

        address = wait_for(lambda: read(address_file).strip(), 120, "the address file",
                           alive=lambda: proc.poll() is None, detail=detail)
        exes = mortard_exes(proc.pid)
        check(exes == [os.path.join(d["BINDIR"], "mortard")],
              f"the script runs {exes}, not the installed mortard", detail())
        r = run([outside_client, address], timeout_s=120)
        check(r.returncode == 0, f"outside_client against {address} failed", r.stdout + detail())
        check("outside_client: 18 rays, 16 hits" in r.stdout, "outside_client's summary",
              r.stdout)
        log(r.stdout.strip())
        os.kill(proc.pid, signal.SIGTERM)
        try:
            status = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            check(False, "the script still runs 60 s after SIGTERM", detail())
        check(status == 0, f"the script exited {status} after SIGTERM", detail())
        check(not os.path.exists(address_file), "the address file outlived the job", detail())
    finally:
        if proc.poll() is None:
            kill_tree(proc.pid)
            proc.wait()


def test():
    with tempfile.TemporaryDirectory(prefix="mortar-install-") as tmp:
        prefix = os.path.join(tmp, "prefix")
        r = run([CMAKE, "--install", BUILD_DIR, "--prefix", prefix], timeout_s=120)
        check(r.returncode == 0, "cmake --install failed", r.stdout)
        log(f"cmake --install: {len(installed_files(prefix))} files under {prefix}")
        check_tree(prefix)
        check_systemd_unit(prefix, tmp)
        check_header_staging_fails(tmp)
        r = run(["bash", "-n", os.path.join(prefix, DIRS["DATADIR"], "mortar", "slurm",
                                            "mortard.sbatch")])
        check(r.returncode == 0, "the installed mortard.sbatch is not valid bash", r.stdout)
        outside_client = build_outside_project(prefix, os.path.join(tmp, "outside"))
        log("outside project built against the prefix")
        serve_and_query(prefix, tmp, outside_client)


main(test)
