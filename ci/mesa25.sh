#!/usr/bin/env bash
# Mesa 25's lavapipe (what Debian 13 and Ubuntu 24.04+ ship) on Debian 12 without touching the
# machine's apt sources: the bookworm-backports .debs (mesa-vulkan-drivers and the newer libdrm
# it needs; its LLVM 15 is Debian 12's own) are downloaded once into a cache folder, checked
# against their pinned SHA-256, and unpacked there.
#
#   ci/mesa25.sh                 # fetch (once) and print the folder
#   ci/mesa25.sh COMMAND ARGS... # run COMMAND with lavapipe 25 as the only Vulkan driver
#
# Cache: $PERSONA_CACHE (default ~/.cache/persona)/mesa-25.0.7. Needs curl or wget, dpkg-deb.
set -euo pipefail
version=25.0.7-2~bpo12+1
drm=2.4.123-1~bpo12+1
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
cache=${PERSONA_CACHE:-$HOME/.cache/persona}/mesa-25.0.7
debs=(
  "pool/main/m/mesa/mesa-vulkan-drivers_${version}_amd64.deb 3899f1800424c60a05df5d6913076a526ca8fdbabec43672cd397563d1ca3263"
  "pool/main/libd/libdrm/libdrm2_${drm}_amd64.deb 9cc2f341964286295124a32d3625edb76730500625e54a1e682761f883064d7b"
  "pool/main/libd/libdrm/libdrm-amdgpu1_${drm}_amd64.deb 334e2ae389af0e9cb607c2ccfbbf7ae9feb34131ff998550baeffeeae6cda296"
)
[ "$(uname -m)" = x86_64 ] || { echo "ci/mesa25.sh: only x86_64 is pinned" >&2; exit 1; }
lib=$cache/root/usr/lib/x86_64-linux-gnu
icd=$cache/lvp_icd.json
if [ ! -f "$icd" ]; then
  command -v dpkg-deb >/dev/null || { echo "ci/mesa25.sh: dpkg-deb is needed" >&2; exit 1; }
  tmp=$(mktemp -d "${cache%/*}/.mesa25.XXXXXX" 2>/dev/null || { mkdir -p "${cache%/*}" && mktemp -d "${cache%/*}/.mesa25.XXXXXX"; })
  trap 'rm -rf "$tmp"' EXIT
  for entry in "${debs[@]}"; do
    read -r path sum <<<"$entry"
    file=$tmp/${path##*/}
    echo "ci/mesa25.sh: fetching ${path##*/}" >&2
    if command -v curl >/dev/null; then
      curl -fsSL --retry 3 -o "$file" "$mirror/$path"
    else
      wget -q -O "$file" "$mirror/$path"
    fi
    echo "$sum  $file" | sha256sum -c --quiet - || { echo "ci/mesa25.sh: ${path##*/}: checksum mismatch" >&2; exit 1; }
    dpkg-deb -x "$file" "$tmp/root"
  done
  # The package's manifest names /usr/lib/...; this one names the unpacked library.
  sed "s#\"library_path\": *\"[^\"]*\"#\"library_path\": \"$lib/libvulkan_lvp.so\"#" "$tmp/root/usr/share/vulkan/icd.d/lvp_icd.json" >"$tmp/lvp_icd.json"
  grep -q "$lib/libvulkan_lvp.so" "$tmp/lvp_icd.json" || { echo "ci/mesa25.sh: unexpected manifest" >&2; exit 1; }
  rm -f "$tmp"/*.deb
  rm -rf "$cache"
  mv "$tmp" "$cache"
  trap - EXIT
fi
if [ $# -eq 0 ]; then
  echo "$cache"
  exit 0
fi
export VK_ICD_FILENAMES=$icd VK_DRIVER_FILES=$icd
export LD_LIBRARY_PATH=$lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
exec "$@"
