#!/bin/sh
# Build the interface packages in msgs/ (zed_msgs, hri_msgs, readtheroom_msgs) with the
# rosidl generators from PyPI and install them into a venv, as if it were a ROS prefix:
# the libraries go to VENV/lib (on LD_LIBRARY_PATH through ros_wheels_bootstrapper), the
# Python packages to its site-packages. Needs cmake and cc on a cache miss; `make msgs`
# runs it.
#   usage: msgs/build.sh [--cached-only] VENV [BUILD_DIR]
# The installed files are a pure function of the files below msgs/, the ROS wheels and
# numpy installed in VENV, its Python and its path, so they are cached under
# $MSGS_CACHE/<sha256 of those>/ (default ~/.cache/readtheroom/msgs): a hit only copies.
# --cached-only installs from the cache or exits 3 without building (make uses it to skip
# installing cmake and g++ when they are not needed).
set -eu
cached_only=
if [ "${1:-}" = --cached-only ]; then cached_only=1; shift; fi
venv=$(cd "$1" && pwd)
here=$(cd "$(dirname "$0")" && pwd)
build=${2:-$here/../build/msgs}
jobs=${MSGS_JOBS:-$(nproc 2>/dev/null || echo 2)}
cache_root=${MSGS_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/readtheroom/msgs}
packages="zed_msgs hri_msgs readtheroom_msgs"

key=$("$venv/bin/python" "$here/cache_key.py" $packages)
cached=$cache_root/$key

if [ ! -d "$cached" ]; then
  [ -z "$cached_only" ] || { echo "msgs: not cached ($cached)"; exit 3; }
  mkdir -p "$cache_root" "$build"
  # Build into a staging prefix next to the cache, then rename: a build that fails or
  # is interrupted leaves no half-filled cache entry, and two builds racing both end
  # with a complete one.
  stage=$(mktemp -d "$cache_root/.build.XXXXXX")
  trap 'rm -rf "$stage"' EXIT
  export AMENT_PREFIX_PATH="$venv"
  # The packages depend only on messages already in the venv, not on each other.
  for pkg in $packages; do
    echo "msgs: building $pkg"
    log=$build.$pkg.log
    cmake -S "$here/$pkg" -B "$build/$pkg" -DCMAKE_PREFIX_PATH="$venv" \
      -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$venv/bin/python" \
      -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release > "$log" 2>&1 \
      || { tail -30 "$log"; exit 1; }
    cmake --build "$build/$pkg" -j "$jobs" >> "$log" 2>&1 || { tail -30 "$log"; exit 1; }
    DESTDIR="$stage/root" cmake --install "$build/$pkg" >> "$log" 2>&1 \
      || { tail -30 "$log"; exit 1; }
  done
  mv "$stage/root$venv" "$stage/files"
  if ! mv -T "$stage/files" "$cached" 2>/dev/null; then
    [ -d "$cached" ] || { echo "msgs: cannot write the cache entry $cached"; exit 1; }
  fi
  echo "msgs: cached in $cached"
else
  echo "msgs: installing from the cache $cached"
fi
cp -R "$cached/." "$venv/"
"$venv/bin/python" -c "import zed_msgs.msg, hri_msgs.msg, readtheroom_msgs.msg" \
  && echo "msgs: zed_msgs, hri_msgs and readtheroom_msgs import"
