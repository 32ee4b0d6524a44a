#!/usr/bin/python3
"""The rooms of the repository and the one-way dependencies between them (README, Layout).

Checks that every source file in a room includes only headers of the rooms below it, and that the
binaries which must run without MPI or Embree (mortar-mesh, mortar-query) do not load them.
The CMake configure step holds the same order for the libraries' link lines.

Usage: rooms_test.py SOURCE_DIR BIN_DIR
"""
import os
import re
import subprocess
import sys

# room -> the project rooms its files may include ("mortar" and "grpc" are proto/'s generated
# headers).
ALLOWED = {
    "common": {"common"},
    "mesh": {"common", "mesh"},
    "partition": {"common", "mesh", "partition"},
    "raycast": {"common", "mesh", "partition", "raycast"},
    "server": {"common", "mesh", "partition", "raycast", "server", "mortar", "grpc"},
    "client": {"common", "client", "mortar", "grpc"},
}
ROOMS = set(ALLOWED) | {"mortar", "grpc", "tests", "proto"}
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^/"]+)/')

# binary -> libraries (by substring of its NEEDED entries) it must not load.
NOT_LOADED = {"mortar-mesh": ["mpi", "embree", "grpc"], "mortar-query": ["mpi", "embree", "tbb"]}


def include_violations(source_dir):
    bad = []
    for room, allowed in ALLOWED.items():
        for top, _, files in os.walk(os.path.join(source_dir, room)):
            for name in files:
                if not name.endswith((".h", ".cc")):
                    continue
                path = os.path.join(top, name)
                with open(path, encoding="utf-8") as f:
                    for number, line in enumerate(f, 1):
                        m = INCLUDE.match(line)
                        if m and m.group(1) in ROOMS and m.group(1) not in allowed:
                            rel = os.path.relpath(path, source_dir)
                            bad.append(f"{rel}:{number}: {room}/ includes {m.group(1)}/ "
                                       f"({line.strip()})")
    return bad


def needed(binary):
    out = subprocess.run(["readelf", "-d", binary], capture_output=True, text=True, check=True)
    return re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", out.stdout)


def main():
    source_dir, bin_dir = sys.argv[1], sys.argv[2]
    failures = include_violations(source_dir)
    for binary, banned in NOT_LOADED.items():
        libs = needed(os.path.join(bin_dir, binary))
        loaded = [lib for lib in libs if any(b in lib.lower() for b in banned)]
        if not libs:
            failures.append(f"{binary}: readelf found no shared libraries at all")
        failures += [f"{binary} loads {lib}" for lib in loaded]
        if libs and not loaded:
            print(f"{binary}: {len(libs)} shared libraries, none of {', '.join(banned)}")
    for f in failures:
        print("FAIL:", f)
    if failures:
        sys.exit(1)
    print("OK every room includes only the rooms below it")


if __name__ == "__main__":
    main()
