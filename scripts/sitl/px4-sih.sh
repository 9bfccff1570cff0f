#!/usr/bin/env bash
# Start PX4 SITL with its built-in SIH quadrotor (airframe 10040 sihsim_quadx), headless, from a binary you built
# from PX4's source (make px4_sitl; see PX4's own developer guide). Runs in the foreground; SIGINT/SIGTERM stop it.
#
#   PVTOL_PX4=/path/to/build/px4_sitl_default/bin/px4 PVTOL_PX4_ETC=/path/to/build/px4_sitl_default/etc \
#   scripts/sitl/px4-sih.sh [WORKDIR] [INSTANCE]
#
# Ports of instance i (PX4's own layout): the GCS link sends to udp 127.0.0.1:14550 (ground truth
# HIL_STATE_QUATERNION for `pvtol mocap-from-mavlink`), the offboard (onboard API) link sends to 14540+i
# (`pvtol fly`). MAV_SYS_ID is i+1. Parameters: the airframe's own defaults; `pvtol fly` needs none changed.
set -euo pipefail
bin="${PVTOL_PX4:?set PVTOL_PX4 to build/px4_sitl_default/bin/px4}"
etc="${PVTOL_PX4_ETC:?set PVTOL_PX4_ETC to build/px4_sitl_default/etc}"
[ -x "$bin" ] || { echo "px4-sih.sh: $bin is not an executable" >&2; exit 2; }
[ -d "$etc" ] || { echo "px4-sih.sh: $etc is not a directory" >&2; exit 2; }
instance="${2:-0}"
work="${1:-${TMPDIR:-/tmp}/pvtol-px4-$instance}"
mkdir -p "$work"
cd "$work"
rm -f parameters.bson parameters_backup.bson  # a fresh vehicle: the airframe's defaults, not a previous run's
export PX4_SIM_MODEL=sihsim_quadx PX4_SIMULATOR=sihsim HEADLESS=1
exec "$bin" -i "$instance" -d "$etc" </dev/null
