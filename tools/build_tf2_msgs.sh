#!/usr/bin/env bash
# Build the wire-identical tf2_msgs (interfaces/tf2_msgs) into the venv, where no tf2_msgs
# is importable (the pip world: tf2_msgs has no wheel). A ROS 2 install keeps its own.
# Usage: tools/build_tf2_msgs.sh VENV        Called by `make setup`; idempotent.
# The venv's build carries a stamp (a hash of interfaces/tf2_msgs and of this script): a build
# from other sources (an older script's, without a RUNPATH) is replaced. The new files go in
# by rename, so processes running on the old ones keep them.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$(cd "${1:?usage: build_tf2_msgs.sh VENV}" && pwd -P)
py="$venv/bin/python"
stamp="$venv/.tf2_msgs.stamp"
sources=$(cd "$root" && find interfaces/tf2_msgs tools/build_tf2_msgs.sh -type f | LC_ALL=C sort \
  | xargs sha256sum | sha256sum | cut -d' ' -f1)
# Whether tf2_msgs imports and is a ROS install's own or this venv's build of these sources.
up_to_date() {
  local where
  where=$("$py" -c 'import tf2_msgs.msg, os; print(os.path.realpath(tf2_msgs.__file__))' \
    2>/dev/null) || return 1
  case "$where" in
    "$venv"/*) [[ -f "$stamp" && "$(cat "$stamp")" == "$sources" ]] ;;
    *) return 0 ;;  # a ROS install's own
  esac
}
up_to_date && exit 0
# One build at a time per venv (several worktrees may share one).
exec 9>"$venv/.tf2_msgs.lock"
flock 9
up_to_date && exit 0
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
stage="$build.stage"
started=$(date +%s)
echo "building tf2_msgs (interfaces/tf2_msgs) into $venv ..."
log="$build.log"
rm -rf "$build" "$stage"
mkdir -p "$build"
{
  env AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 \
    LD_LIBRARY_PATH="$libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" bash -c '
    set -e
    cmake -S "$1/interfaces/tf2_msgs" -B "$2" -DCMAKE_INSTALL_PREFIX="$3" \
      -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$3/bin/python" \
      -DPIP_PYTHON_INCLUDES="$4"
    cmake --build "$2" -j "$(nproc)"
    DESTDIR="$5" cmake --install "$2"' _ "$root" "$build" "$venv" "$includes" "$stage"
  # Into the venv: each file copied next to its place, then renamed over the old one.
  (cd "$stage$venv" && find . -type f -o -type l) | while read -r f; do
    mkdir -p "$(dirname "$venv/$f")"
    cp -P "$stage$venv/$f" "$venv/$f.new.$$"
    mv -f "$venv/$f.new.$$" "$venv/$f"
  done
} >"$log" 2>&1 || { echo "error: the tf2_msgs build failed; see $log" >&2; tail -20 "$log" >&2; exit 1; }
rm -rf "$stage"
if ! "$py" -c 'from tf2_msgs.msg import TFMessage' >>"$log" 2>&1; then
  echo "error: tf2_msgs built but does not import; see $log" >&2
  exit 1
fi
echo "$sources" >"$stamp"
echo "tf2_msgs built in $(( $(date +%s) - started )) s"
