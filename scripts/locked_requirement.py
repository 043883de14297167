"""Print a package's pin from uv.lock as a hash-checked requirement line for pip.

    python3 scripts/locked_requirement.py uv   ->   uv==0.13.15 --hash=sha256:... ...

scripts/test and the Dockerfile install uv itself this way (``pip install --require-hashes``),
at the version and with the files the lock names, before uv installs the rest from the lock.
Only the standard library: it runs before anything is installed.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

LOCK = Path(__file__).resolve().parents[1] / "uv.lock"


def requirement(name: str, lock: Path = LOCK) -> str:
    """``name==version`` with a ``--hash`` for each of its files (sdist and wheels)."""
    packages = tomllib.loads(lock.read_text())["package"]
    pinned = [package for package in packages if package["name"] == name]
    if len(pinned) != 1:
        found = "no version" if not pinned else f"{len(pinned)} versions"
        raise SystemExit(f"{lock.name} locks {found} of {name!r}: expected exactly one")
    (package,) = pinned
    files = ([package["sdist"]] if "sdist" in package else []) + package.get("wheels", [])
    hashes = " ".join(f"--hash={file['hash']}" for file in files)
    return f"{name}=={package['version']} {hashes}"


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit("usage: python3 scripts/locked_requirement.py PACKAGE")
    print(requirement(sys.argv[1]))
