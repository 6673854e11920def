#!/usr/bin/env bash
# The test command of the README: every test on the Vulkan device (lavapipe here), with the
# Khronos validation layer on.
set -euo pipefail
cd "$(dirname "$0")/.."
ci/setup.sh
export PERSONA_VALIDATION=1
cargo test --workspace --locked "$@"
