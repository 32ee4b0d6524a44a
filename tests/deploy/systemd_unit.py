"""deploy/systemd/mortard.service as systemd would install and run it, for tests on machines
where systemd is not PID 1: the unit with its install paths pointed at this checkout and a
temporary /etc/mortar, and its Environment=, EnvironmentFile= and Exec lines expanded by
systemd's rules (specifiers, "${VAR}" as one word, "$VAR" split at whitespace)."""

import os
import re
import shlex

from deploy_test_util import SOURCE_DIR, check, read

UNIT = SOURCE_DIR + "/deploy/systemd/mortard.service"


def installed_text(etc_dir):
    """The unit as installed from this checkout: /opt/mortar is the checkout, /etc/mortar is
    etc_dir."""
    return read(UNIT).replace("/opt/mortar", SOURCE_DIR).replace("/etc/mortar", etc_dir)


def parse(text):
    """{section: [(key, value), ...]}, continuation lines joined."""
    sections, current = {}, None
    for line in re.sub(r"\\\n", " ", text).splitlines():
        line = line.strip()
        if not line or line[0] in "#;":
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), [])
        else:
            key, _, value = line.partition("=")
            current.append((key.strip(), value.strip()))
    return sections


def values(section, key):
    return [v for k, v in section if k == key]


def environment(service):
    """Environment= assignments, then the EnvironmentFile= ones over them ("-": optional)."""
    env = {}
    for value in values(service, "Environment"):
        for word in shlex.split(value):
            name, _, val = word.partition("=")
            env[name] = val
    for path in values(service, "EnvironmentFile"):
        optional = path.startswith("-")
        path = path.lstrip("-")
        if optional and not os.path.exists(path):
            continue
        for line in read(path).splitlines():
            line = line.strip()
            if line and line[0] not in "#;":
                name, _, val = line.partition("=")
                env[name.strip()] = " ".join(shlex.split(val))
    return env


def command(line, env, runtime_dir):
    """argv of an Exec line: %t is runtime_dir; "$VAR" alone splits, "${VAR}" stays one word."""
    check(line[:1] not in "-@:+!", "Exec prefixes are not modelled here: " + line)
    line = line.replace("%t", runtime_dir).replace("%%", "%")
    argv = []
    for word in shlex.split(line):
        alone = re.fullmatch(r"\$([A-Za-z_][A-Za-z0-9_]*)", word)
        if alone:
            argv += env.get(alone.group(1), "").split()
        else:
            argv.append(re.sub(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}",
                               lambda m: env.get(m.group(1), ""), word))
    return argv
