#!/usr/bin/env bash
# Build the interface packages in interfaces/ (tf2_msgs, simulation_interfaces)
# into a venv of PyPI ROS 2 wheels, which has neither:
#
#     tools/build_interfaces.sh <venv>
#
# `make install` runs this after installing requirements-interfaces.txt.  The
# packages are installed into the venv prefix itself (colcon --merge-install),
# so `<venv>/bin/python -c "import tf2_msgs.msg"` works with nothing sourced.
# A package that the venv's Python already imports from elsewhere (a ROS 2
# install on PYTHONPATH) is not built: the distribution's package is used.
# The definitions are field-for-field those of ROS 2 Jazzy (type hashes match
# a real install; test/test_interfaces.py checks TFMessage against rosbags).
# Exits non-zero, with one line saying why, when the build fails.
set -euo pipefail

venv=$(cd "${1:?usage: $0 <venv>}" && pwd)
root=$(cd "$(dirname "$0")/.." && pwd)
# one build directory per venv: CMake caches the Python interpreter
build=${TERRASIM_INTERFACES_BUILD:-$root/build/interfaces$( [ "$(basename "$venv")" = .venv ] || echo "-$(basename "$venv")")}

export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export PATH="$venv/bin:$PATH"
export HOME=${HOME:-$root}

packages=()
for pkg in tf2_msgs simulation_interfaces; do
  where=$("$venv/bin/python" - "$pkg" <<'PY' 2>/dev/null || true
import importlib, sys
try:
    m = importlib.import_module(sys.argv[1] + '.msg')
    print(m.__file__)
except Exception:
    pass
PY
)
  if [ -n "$where" ] && [[ "$where" != "$venv"/* ]]; then
    echo "build_interfaces: $pkg comes from $(dirname "$(dirname "$where")"); not building it"
  else
    packages+=("$pkg")
  fi
done
[ ${#packages[@]} -gt 0 ] || exit 0

mkdir -p "$build"
# colcon-cmake runs make with -l <cores>, which on a loaded machine drops to one
# job at a time, and adds nothing when MAKEFLAGS is set (as under `make
# install`): ask for the cores explicitly.
case " ${MAKEFLAGS:-} " in
  *-j*|*jobserver*) ;;
  *) export MAKEFLAGS="${MAKEFLAGS:-} -j$(nproc)" ;;
esac
log="$build/build.log"
start=$SECONDS
if ! colcon --log-base "$build/log" build --merge-install --install-base "$venv" \
      --build-base "$build" --base-paths "$root/interfaces" \
      --packages-select "${packages[@]}" \
      --event-handlers console_direct- \
      --cmake-args -DBUILD_TESTING=OFF -DTERRASIM_PYTHON_ONLY=ON \
        -DCMAKE_PROJECT_INCLUDE="$root/interfaces/fix_imported_includes.cmake" \
      >"$log" 2>&1; then
  echo "build_interfaces: building ${packages[*]} failed (last lines of $log below)" >&2
  tail -n 25 "$log" >&2
  exit 1
fi
for pkg in "${packages[@]}"; do
  "$venv/bin/python" -c "import $pkg.msg" || {
    echo "build_interfaces: $pkg was built but does not import from $venv/bin/python" >&2
    exit 1
  }
done
echo "build_interfaces: built ${packages[*]} into $venv in $((SECONDS - start)) s"
