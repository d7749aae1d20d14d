#!/usr/bin/env python3
"""One build serves every command the docs show.

After the tests' build (`cargo nextest run --release --workspace`), building any documented
package on its own (`cargo run --release -p P` builds P's binaries) must compile nothing:
every dependency was already built with the same features. Without the workspace-hack
crate (managed by `cargo hakari`), cargo unifies features only over the packages of one
command, and each `-p P` rebuilt serde, syn, iceoryx2, … with its own feature set.

Usage: scripts/check_one_build.py PACKAGE... (exit 1 naming the packages that rebuilt what).
"""
import json
import subprocess
import sys


def rebuilt(package):
    """The libraries `cargo build --release -p PACKAGE --bins` compiled (not fresh)."""
    out = subprocess.run(
        ["cargo", "build", "--release", "-p", package, "--bins", "--message-format=json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    if out.returncode != 0:
        sys.exit(f"check_one_build: cargo build -p {package} failed:\n{out.stderr}")
    names = []
    for line in out.stdout.splitlines():
        try:
            msg = json.loads(line)
        except json.JSONDecodeError:
            continue
        if msg.get("reason") != "compiler-artifact" or msg.get("fresh", True):
            continue
        # A binary nothing had built yet is a first build, not a rebuild; the libraries
        # under it (every dependency) must be fresh.
        if "bin" in msg["target"]["kind"]:
            continue
        names.append(msg["target"]["name"])
    return names


def main():
    packages = sys.argv[1:]
    if not packages:
        sys.exit(__doc__)
    bad = {p: r for p in packages if (r := rebuilt(p))}
    for p, r in bad.items():
        shown = ", ".join(r[:12]) + (" …" if len(r) > 12 else "")
        print(f"check_one_build: -p {p} rebuilt {len(r)} crates: {shown}")
    if bad:
        print("check_one_build: run `cargo hakari generate && cargo hakari manage-deps` "
              "(cargo install cargo-hakari) and keep the workspace's own crate features "
              "the same for every dependent", file=sys.stderr)
        sys.exit(1)
    print(f"check_one_build: {len(packages)} packages, nothing rebuilt after the workspace build")


if __name__ == "__main__":
    main()
