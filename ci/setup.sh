#!/usr/bin/env bash
# Installs what building and running persona needs on Debian/Ubuntu, when it is missing:
# the Vulkan loader, Mesa's lavapipe (software Vulkan), the Khronos validation layer, and
# shaderc/glslang static libraries for compiling the GLSL kernels at build time.
set -euo pipefail
packages=(mesa-vulkan-drivers vulkan-validationlayers libvulkan-dev libshaderc-dev glslang-dev spirv-tools pkg-config)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "ci/setup.sh: installing ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
if ! command -v cargo >/dev/null; then
  echo "ci/setup.sh: cargo not found; install Rust (https://rustup.rs)" >&2
  exit 1
fi
