#!/usr/bin/env bash
# The test command of the README: every test on the Vulkan device (lavapipe here), with the
# Khronos validation layer on.
set -euo pipefail
cd "$(dirname "$0")/.."
ci/setup.sh
# LPIPS weights, once, outside the clone (~/.cache/persona); offline, their tests skip with a
# note (and fail under CI=true).
tools/lpips-weights.sh || echo "note: could not fetch the LPIPS weights; LPIPS fixture tests will skip"
export PERSONA_VALIDATION=1
cargo test --workspace --locked "$@"
