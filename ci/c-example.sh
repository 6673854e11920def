#!/usr/bin/env bash
# Builds the C ABI (capi/, header generated into capi/include/persona.h) and the C example with
# the system C compiler, then runs it: a host-made Vulkan device and storage image, two frames of
# the built-in avatar rendered into it through the ABI with a timeline semaphore, written as a PNG.
set -euo pipefail
cd "$(dirname "$0")/.."
ci/setup.sh
profile=${PROFILE:-debug}
flag=""
[ "$profile" = release ] && flag="--release"
cargo build -p persona-capi --locked $flag
# Cargo's output folder: target/, or CARGO_TARGET_DIR where the caller moved it.
target=${CARGO_TARGET_DIR:-target}
case $target in /*) ;; *) target=$PWD/$target ;; esac
out=$target/c-example
mkdir -p "$out"
cc -std=c11 -Wall -Wextra -Wno-missing-field-initializers -Werror -O2 examples/c/render.c -I capi/include -L "$target/$profile" -lpersona -lvulkan \
  -Wl,-rpath,"$target/$profile" -o "$out/render"
"$out/render" "$out/avatar.png" "${SIZE:-256}"
