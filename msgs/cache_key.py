"""Print the cache key of the msgs/ build: sha256 of everything its output depends on.

The installed files are a pure function of the build inputs below msgs/, the ROS wheels
(generators, std_msgs, ...) and numpy installed in the interpreter running this, that
interpreter's version, and the venv's path: a few installed text files name it (CMake's
export of the Python extension's numpy include directory, ament's local_setup.sh), so a
venv elsewhere gets its own entry. Run by msgs/build.sh with the venv's Python.
    usage: python msgs/cache_key.py PACKAGE...
"""

import hashlib
import pathlib
import platform
import sys
from importlib import metadata


def _normalised(name: str) -> str:
    return name.lower().replace("_", "-")


def main(packages: list[str]) -> None:
    here = pathlib.Path(__file__).resolve().parent
    sources = [here / "build.sh", here / "cache_key.py", *sorted(here.glob("cmake/*.cmake"))]
    for package in packages:
        root = here / package
        sources += [root / "CMakeLists.txt", root / "package.xml"]
        sources += sorted(root.glob("msg/*.msg"))
    digest = hashlib.sha256()
    for path in sources:
        digest.update(f"{path.relative_to(here)}\0".encode() + path.read_bytes() + b"\0")
    versions = sorted(
        f"{_normalised(dist.metadata['Name'])}=={dist.version}"
        for dist in metadata.distributions()
        if _normalised(dist.metadata["Name"]).startswith(("ros-", "numpy"))
    )
    digest.update("\n".join([sys.version, sys.prefix, platform.machine(), *versions]).encode())
    print(digest.hexdigest())


if __name__ == "__main__":
    main(sys.argv[1:])
