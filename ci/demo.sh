#!/usr/bin/env bash
# The main job of the README: the built-in demo (no download, no licensed data).
set -euo pipefail
cd "$(dirname "$0")/.."
ci/setup.sh
cargo run --release --locked -p persona -- demo "$@"
