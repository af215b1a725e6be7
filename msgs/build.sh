#!/bin/sh
# Build the interface packages in msgs/ (zed_msgs, hri_msgs, readtheroom_msgs) with the
# rosidl generators from PyPI and install them into a venv, as if it were a ROS prefix:
# the libraries go to VENV/lib (on LD_LIBRARY_PATH through ros_wheels_bootstrapper), the
# Python packages to its site-packages. Needs cmake and cc; `make msgs` runs it.
#   usage: msgs/build.sh VENV [BUILD_DIR]
set -eu
venv=$(cd "$1" && pwd)
here=$(cd "$(dirname "$0")" && pwd)
build=${2:-$here/../build/msgs}
jobs=${MSGS_JOBS:-2}
export AMENT_PREFIX_PATH="$venv"
for pkg in zed_msgs hri_msgs readtheroom_msgs; do
  echo "msgs: building $pkg"
  cmake -S "$here/$pkg" -B "$build/$pkg" -DCMAKE_PREFIX_PATH="$venv" \
    -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$venv/bin/python" \
    -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release > "$build.$pkg.log" 2>&1 \
    || { tail -30 "$build.$pkg.log"; exit 1; }
  cmake --build "$build/$pkg" -j "$jobs" >> "$build.$pkg.log" 2>&1 || { tail -30 "$build.$pkg.log"; exit 1; }
  cmake --install "$build/$pkg" >> "$build.$pkg.log" 2>&1 || { tail -30 "$build.$pkg.log"; exit 1; }
done
"$venv/bin/python" -c "import zed_msgs.msg, hri_msgs.msg, readtheroom_msgs.msg" \
  && echo "msgs: zed_msgs, hri_msgs and readtheroom_msgs import"
