#!/usr/bin/env bash
# Set up (scripts/setup_env.sh: .venv + colcon build), then run the test suite against that build.
# Extra arguments go to pytest instead of the default `test/`, e.g.  bash scripts/test.sh -k packaging
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup_env.sh"
# shellcheck source=scripts/env.sh
source "$root/scripts/env.sh"
# The tests reuse the install setup_env.sh just built instead of building a second one (see test/conftest.py).
export CATENARY_INSTALL_PREFIX="$CATENARY_INSTALL_BASE/catenary_ros"

cd "$root"
# pytest's exit status is this script's: 5 (no test collected) fails as any other non-zero one.
exec python -m pytest -q "${@:-test/}"
