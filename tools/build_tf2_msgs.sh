#!/usr/bin/env bash
# Build the wire-identical tf2_msgs (interfaces/tf2_msgs) into the venv, where no tf2_msgs
# is importable (the pip world: tf2_msgs has no wheel). A ROS 2 install keeps its own.
# Usage: tools/build_tf2_msgs.sh VENV        Called by `make setup`; idempotent.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$(cd "${1:?usage: build_tf2_msgs.sh VENV}" && pwd)
py="$venv/bin/python"
if "$py" -c 'import tf2_msgs.msg' 2>/dev/null; then
  exit 0  # a ROS install's own, or built before
fi
for tool in cmake cc c++; do
  command -v "$tool" >/dev/null || {
    echo "error: building tf2_msgs needs cmake and a C/C++ compiler; '$tool' not found" \
         "(Debian/Ubuntu: sudo apt install cmake g++)" >&2
    exit 1
  }
done
site=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
# What the wheels' bootstrapper would set (cmake runs python often: no re-exec each time).
libs="$venv/lib"
for d in "$site"/ros_*.libs; do libs="$libs:$d"; done
includes=$("$py" -c 'import sysconfig, numpy; print(sysconfig.get_paths()["include"] + ";" + numpy.get_include())')
build="$root/build/tf2_msgs"
started=$(date +%s)
echo "building tf2_msgs (interfaces/tf2_msgs) into $venv ..."
export AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export LD_LIBRARY_PATH="$libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
log="$build.log"
mkdir -p "$(dirname "$build")"
{
  cmake -S "$root/interfaces/tf2_msgs" -B "$build" -DCMAKE_INSTALL_PREFIX="$venv" \
    -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$py" \
    -DPIP_PYTHON_INCLUDES="$includes"
  cmake --build "$build" -j "$(nproc)"
  cmake --install "$build"
} >"$log" 2>&1 || { echo "error: the tf2_msgs build failed; see $log" >&2; tail -20 "$log" >&2; exit 1; }
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
if ! "$py" -c 'from tf2_msgs.msg import TFMessage' >>"$log" 2>&1; then
  echo "error: tf2_msgs built but does not import; see $log" >&2
  exit 1
fi
echo "tf2_msgs built in $(( $(date +%s) - started )) s"
