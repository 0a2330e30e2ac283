#!/usr/bin/env bash
# The ROS workspace route: `colcon build` of this package (colcon from PyPI) into a
# throw-away workspace, then every executable installed into lib/ur5e_impulse_twin/
# (where `ros2 run ur5e_impulse_twin <exe>` looks) must run `--help`.
# Usage: test/colcon_check.sh VENV_BIN
set -euo pipefail
bin=${1:?usage: colcon_check.sh VENV_BIN}
bin=$(cd "$bin" && pwd)
repo=$(cd "$(dirname "$0")/.." && pwd)
ws=$(mktemp -d "${TMPDIR:-/tmp}/ur5e_twin_ws.XXXXXX")
trap 'rm -rf "$ws"' EXIT
mkdir -p "$ws/src"
# A copy, so the build leaves nothing in the checkout.
tar -C "$repo" --exclude=.venv --exclude=.git --exclude=out --exclude=build --exclude=install --exclude=log \
    -cf - . | tar -C "$ws/src" --one-top-level=ur5e_impulse_twin -xf -
cd "$ws"
PATH="$bin:$PATH" "$bin/colcon" --log-base "$ws/log" build --base-paths src \
    --build-base "$ws/build" --install-base "$ws/install" >"$ws/build.log" 2>&1 || {
    cat "$ws/build.log"; echo "colcon build failed"; exit 1; }
libexec="$ws/install/ur5e_impulse_twin/lib/ur5e_impulse_twin"
share="$ws/install/ur5e_impulse_twin/share"
for f in "$share/ament_index/resource_index/packages/ur5e_impulse_twin" "$share/ur5e_impulse_twin/package.xml" \
         "$share/ur5e_impulse_twin/config/ur5e.yaml"; do
    [ -e "$f" ] || { echo "colcon install lacks $f"; exit 1; }
done
shopt -s nullglob
exes=("$libexec"/*)
[ ${#exes[@]} -gt 0 ] || { echo "no executables in $libexec"; exit 1; }
# Run them the way `ros2 run` would after sourcing the workspace: the installed
# package (not the checkout) on PYTHONPATH, from a neutral directory.
site=$(echo "$ws"/install/ur5e_impulse_twin/lib/python3*/site-packages)
for exe in "${exes[@]}"; do
    (cd "$ws" && PYTHONPATH="$site" "$exe" --help >/dev/null) || { echo "$(basename "$exe") --help failed"; exit 1; }
    echo "colcon: $(basename "$exe") --help ok"
done
# The installed copy finds its config in share/ and computes.
(cd "$ws" && PYTHONPATH="$site" "$libexec/ur5e-twin" impulse --q 0 -1.7 1.9 -1.77 -1.5708 0 --json >/dev/null) \
    || { echo "installed ur5e-twin impulse failed"; exit 1; }
echo "colcon: build and installed executables ok (${#exes[@]} executables)"
