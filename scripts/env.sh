# Source this file (bash) to use the built workspace: `source scripts/env.sh`.
# It activates .venv (if scripts/setup made one), sources /opt/ros/jazzy on a ROS machine, then
# ros2_ws/install/setup.bash, which puts every package and message type on PYTHONPATH and the
# generated libraries on LD_LIBRARY_PATH (PYTHONPATH alone is not enough, see docs/ros-on-pip.md).
# Defaults keep this graph on this machine; export your own values first to override them.
_ftc_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
if [ ! -f "$_ftc_root/ros2_ws/install/setup.bash" ]; then
  echo "scripts/env.sh: the workspace is not built yet; run scripts/setup first" >&2
  unset _ftc_root
  return 1 2>/dev/null || exit 1
fi
case $- in *u*) _ftc_u=1; set +u ;; *) _ftc_u=0 ;; esac  # setup.bash breaks under set -u
if [ "$(cat "$_ftc_root/ros2_ws/.ftc-mode" 2>/dev/null)" = system ]; then
  source /opt/ros/jazzy/setup.bash
else
  export AMENT_PREFIX_PATH="$_ftc_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
if [ -x "$_ftc_root/.venv/bin/python" ]; then
  export VIRTUAL_ENV="$_ftc_root/.venv"
  case ":$PATH:" in *":$VIRTUAL_ENV/bin:"*) ;; *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;; esac
fi
source "$_ftc_root/ros2_ws/install/setup.bash"
[ "$_ftc_u" = 1 ] && set -u
# This graph stays on this machine, over UDP on 127.0.0.1 and without shared memory: the range
# SYSTEM_DEFAULT with the stack's Fast DDS profile, not LOCALHOST, under which rmw_fastrtps adds
# a shared-memory transport whose segments a killed process leaves behind (a SIGSEGV of another
# participant seen). The rule (ftc_common/discovery.py applies the same one in Python): unless
# you set a profile of your own, LOCALHOST (the default) means this profile, and another range
# (SUBNET: a vehicle on another host) drops it, also when this file is sourced again.
_ftc_range="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
case "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" in
  ""|*/fastdds_loopback.xml)
    if [ "${_ftc_range^^}" = LOCALHOST ] || { [ "${_ftc_range^^}" = SYSTEM_DEFAULT ] && [ -n "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ]; }; then
      export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
      export FASTRTPS_DEFAULT_PROFILES_FILE="$_ftc_root/src/ftc_common/config/fastdds_loopback.xml"
    else
      unset FASTRTPS_DEFAULT_PROFILES_FILE
    fi ;;
esac
unset _ftc_range
# builtin transports, where they apply (range SUBNET): UDP only, for the same reason
export FASTDDS_BUILTIN_TRANSPORTS="${FASTDDS_BUILTIN_TRANSPORTS:-UDPv4}"
# One BLAS thread per process: the stack's matrices are 2x2 to 8x8, where OpenBLAS's thread
# wake-ups cost ~90x the work (scipy expm of an 8x8: 3.1 ms with the default threads, 0.034 ms
# with one, measured on this 2-core machine; the metrics' Luenberger replay calls it per step).
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
export FTC_ROOT="$_ftc_root"
unset _ftc_root _ftc_u
