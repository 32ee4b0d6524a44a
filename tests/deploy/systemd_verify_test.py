"""deploy/systemd/mortard.service passes `systemd-analyze verify` without a single complaint,
installed from this checkout, and has the settings the deployment relies on. Skips (with the
reason) where systemd-analyze is missing or cannot verify even a trivial unit here."""

import os
import shutil
import tempfile

import systemd_unit
from deploy_test_util import SOURCE_DIR, check, log, main, read, run, skip


def verify(path):
    # --man=no: Documentation= points into the checkout, not at man pages.
    r = run([ANALYZE, "verify", "--man=no", path], timeout_s=60)
    return r.returncode, r.stdout.strip()


def test():
    with tempfile.TemporaryDirectory(prefix="mortar-systemd-") as tmp:
        trivial = os.path.join(tmp, "trivial.service")
        with open(trivial, "w") as f:
            f.write("[Unit]\nDescription=trivial\n[Service]\nExecStart=/bin/true\n")
        rc, out = verify(trivial)
        if rc != 0 or out:
            skip(f"systemd-analyze verify fails on a trivial unit here (status {rc}): {out}")

        text = systemd_unit.installed_text(os.path.join(tmp, "etc"))
        unit = os.path.join(tmp, "mortard.service")
        with open(unit, "w") as f:
            f.write(text)
        rc, out = verify(unit)
        check(rc == 0 and not out, f"systemd-analyze verify: status {rc}", out)
        log("systemd-analyze verify: no complaint")

        # The same check must notice a broken unit, or passing it proves nothing.
        broken = os.path.join(tmp, "broken.service")
        with open(broken, "w") as f:
            f.write(text.replace("Restart=on-failure", "Restart=sometimes"))
        rc, out = verify(broken)
        check("sometimes" in out, "systemd-analyze verify accepts Restart=sometimes", out)

        service = systemd_unit.parse(text)["Service"]
        check(systemd_unit.values(service, "Restart") == ["on-failure"], "Restart=on-failure")
        check(any(v.startswith("-") for v in systemd_unit.values(service, "EnvironmentFile")),
              "an optional EnvironmentFile=")
        exec_start = systemd_unit.values(service, "ExecStart")
        check(len(exec_start) == 1 and "mortard-run.sh %t/mortar" in exec_start[0],
              "ExecStart runs mortard-run.sh in the runtime directory", str(exec_start))
        helper = read(SOURCE_DIR + "/deploy/systemd/mortard-run.sh")
        check('--config "$config"' in helper and '--pid-file "$dir/mortard.pid"' in helper,
              "mortard-run.sh runs mortard with the config and the pid file")
        exec_stop = systemd_unit.values(service, "ExecStop")
        check(len(exec_stop) == 1 and "mortard-stop.sh" in exec_stop[0],
              "ExecStop is the graceful helper", str(exec_stop))


ANALYZE = shutil.which("systemd-analyze")
if ANALYZE is None:
    skip("systemd-analyze is not installed (Debian: systemd)")
main(test)
