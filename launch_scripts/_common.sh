# Shared set-up for the launch scripts: paths and the environment the nodes need.
# Sourced, not executed.
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PKGS=(common_pkg bag_pkg sim_pkg tracker_pkg validation_pkg bench_pkg)
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYTHONUNBUFFERED=1
export PATH="$VENV/bin:$PATH"

log() { printf '[%s] %s\n' "$(basename "$0")" "$*" >&2; }

ensure_env() {
  # Run setup_env when the venv is missing or out of date (setup_env is quick when it is not).
  "$ROOT/launch_scripts/setup_env" --quiet-if-current
}
