#!/usr/bin/env bash
# Every benchmark in one go on any Vulkan device, one JSON file out: the ceiling, the splat at
# 512x512 and 1024x576, the avatar frame with and without the network, the train steps (cloud
# and avatar), the sort and LPIPS. A few minutes on a GPU; on lavapipe use FRAMES=2.
#
#   benches/gpu.sh [OUT.json]             # default benches/gpu-<date>.json
#   benches/gpu.sh --fetch-loader         # once, on a machine with network: Debian 12's Vulkan
#                                         # loader .deb into benches/.loader (git-ignored), for
#                                         # machines with a GPU driver but no libvulkan.so.1
#
# PERSONA_BIN: the persona binary (default target/release/persona, built when cargo is there).
# FRAMES: timed frames per benchmark (default 20; training steps: half).
set -euo pipefail
cd "$(dirname "$0")/.."
loader_deb=benches/.loader/libvulkan1_1.3.239.0-1_amd64.deb
loader_sha=622f28b807ba55a1f5ad1622ff83aa2c5b11fedbec074850e04c10a8f28b43d3
if [ "${1:-}" = --fetch-loader ]; then
  mkdir -p benches/.loader
  curl -fsSL --retry 3 -o "$loader_deb" "${DEBIAN_MIRROR:-http://deb.debian.org/debian}/pool/main/v/vulkan-loader/${loader_deb##*/}"
  echo "$loader_sha  $loader_deb" | sha256sum -c --quiet -
  echo "benches/gpu.sh: $loader_deb"
  exit 0
fi
out=${1:-benches/gpu-$(date -u +%Y%m%d-%H%M%S).json}
frames=${FRAMES:-20}
steps=$(( frames > 1 ? frames / 2 : 1 ))

# The Vulkan loader: the system's, else the carried .deb unpacked into a temporary folder.
if ! ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1 '; then
  [ -f "$loader_deb" ] || { echo "benches/gpu.sh: no libvulkan.so.1 here; run benches/gpu.sh --fetch-loader where there is network and bring benches/.loader" >&2; exit 1; }
  echo "$loader_sha  $loader_deb" | sha256sum -c --quiet -
  root=$(mktemp -d)
  trap 'rm -rf "$root"' EXIT
  dpkg-deb -x "$loader_deb" "$root"
  export LD_LIBRARY_PATH=$root/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
fi
# The NVIDIA driver's manifest where containers mount it, when no manifest is in the usual places.
if [ -z "${VK_DRIVER_FILES:-}${VK_ICD_FILENAMES:-}" ] && ! ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json >/dev/null 2>&1; then
  for f in /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json /usr/local/nvidia/icd.d/nvidia_icd.json; do
    [ -f "$f" ] && export VK_DRIVER_FILES=$f VK_ICD_FILENAMES=$f && break
  done
fi

bin=${PERSONA_BIN:-target/release/persona}
if [ ! -x "$bin" ]; then
  command -v cargo >/dev/null || { echo "benches/gpu.sh: no $bin and no cargo to build it" >&2; exit 1; }
  cargo build --release --locked -p persona
fi
"$bin" devices

runs=(
  "ceiling|bench ceiling"
  "splat_512|bench splat --width 512 --height 512 --frames $frames"
  "splat_1024x576|bench splat --width 1024 --height 576 --frames $frames"
  "frame_512|bench frame --width 512 --height 512 --frames $frames"
  "frame_1024x576|bench frame --width 1024 --height 576 --frames $frames"
  "frame_deform_512|bench frame --deform --width 512 --height 512 --frames $frames"
  "frame_deform_1024x576|bench frame --deform --width 1024 --height 576 --frames $frames"
  "deform_fwd_152k|bench deform --frames $frames"
  # A GPU with 16-bit floats runs a frame's network in half precision; these keep f32 (on a CPU
  # device they are the runs above again).
  "frame_deform_1024x576_f32|bench frame --deform --width 1024 --height 576 --frames $frames|PERSONA_FP16=0"
  "deform_fwd_152k_f32|bench deform --frames $frames|PERSONA_FP16=0"
  "deform_bwd_152k|bench deform --backward --frames $steps"
  "train_step|bench train-step --frames $steps"
  "train_step_avatar|bench train-step --avatar --frames $steps"
  "train_step_avatar_photo|bench train-step --avatar --photo --frames $steps"
  "train_step_avatar_deform|bench train-step --avatar --deform --frames $steps"
  "sort_10M|bench sort --keys 10000000 --frames $frames"
  "lpips_vgg_512|bench lpips --net vgg --frames $steps"
  "lpips_alex_512|bench lpips --net alex --frames $steps"
)
tmp=$(mktemp)
log=${out%.json}.log
: >"$log"
{
  printf '{"date": "%s", "host": "%s", "results": {' "$(date -u +%FT%TZ)" "$(hostname)"
  sep=""
  for r in "${runs[@]}"; do
    IFS='|' read -r name args envs <<<"$r"
    echo "benches/gpu.sh: $name: $envs persona $args" >&2
    t0=$(date +%s)
    # shellcheck disable=SC2086
    if json=$(env $envs "$bin" $args --json 2>>"$log"); then
      printf '%s"%s": %s' "$sep" "$name" "$(tail -n 1 <<<"$json")"
    else
      printf '%s"%s": {"error": "exit %s, see %s"}' "$sep" "$name" "$?" "$log"
    fi
    sep=", "
    echo "benches/gpu.sh: $name: $(( $(date +%s) - t0 )) s" >&2
  done
  printf '}}\n'
} >"$tmp"
mv "$tmp" "$out"
echo "benches/gpu.sh: wrote $out (stderr of each run in $log)"
