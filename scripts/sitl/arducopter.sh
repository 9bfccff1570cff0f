#!/usr/bin/env bash
# Start ArduCopter SITL headless (no MAVProxy) with the port layout of the README, from a binary you built from
# ArduPilot's source (./waf copter; see ArduPilot's own BUILD.md). Runs in the foreground; SIGINT/SIGTERM stop it.
#
#   PVTOL_ARDUCOPTER=/path/to/build/sitl/bin/arducopter \
#   PVTOL_ARDUCOPTER_DEFAULTS=/path/to/Tools/autotest/default_params/copter.parm \
#   scripts/sitl/arducopter.sh [WORKDIR]
#
# Ports (instance 0): SERIAL0 -> udp 127.0.0.1:14550 (ground truth SIMSTATE for `pvtol mocap-from-mavlink`),
# SERIAL1 tcp:5762 (a ground station, e.g. MAVProxy), SERIAL2 -> udp 127.0.0.1:14540 (`pvtol fly`).
# Parameters: the SITL's own defaults (copter.parm) plus only what `pvtol fly` requires, in WORKDIR/pvtol.parm:
#   GUID_OPTIONS 8   SET_ATTITUDE_TARGET thrust is thrust, not a climb rate (the loop refuses to arm without it)
# Extra parameter files: PVTOL_ARDUCOPTER_EXTRA_PARM (comma-separated), appended after these.
set -euo pipefail
bin="${PVTOL_ARDUCOPTER:?set PVTOL_ARDUCOPTER to the arducopter SITL binary}"
defaults="${PVTOL_ARDUCOPTER_DEFAULTS:?set PVTOL_ARDUCOPTER_DEFAULTS to Tools/autotest/default_params/copter.parm}"
[ -x "$bin" ] || { echo "arducopter.sh: $bin is not an executable" >&2; exit 2; }
[ -f "$defaults" ] || { echo "arducopter.sh: $defaults does not exist" >&2; exit 2; }
work="${1:-${TMPDIR:-/tmp}/pvtol-arducopter}"
mkdir -p "$work"
cd "$work"
printf 'GUID_OPTIONS 8\n' > pvtol.parm
parms="$defaults,$work/pvtol.parm${PVTOL_ARDUCOPTER_EXTRA_PARM:+,$PVTOL_ARDUCOPTER_EXTRA_PARM}"
gcs_out="${PVTOL_SITL_GCS_PORT:-14550}"
fly_out="${PVTOL_SITL_FLY_PORT:-14540}"
tcp_port="${PVTOL_SITL_TCP_PORT:-5762}"
speedup="${PVTOL_SITL_SPEEDUP:-1}"
exec "$bin" --model quad --speedup "$speedup" -I0 --wipe --defaults "$parms" \
    --serial0 "udpclient:127.0.0.1:$gcs_out" --serial1 "tcp:$tcp_port" --serial2 "udpclient:127.0.0.1:$fly_out"
