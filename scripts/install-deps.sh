#!/usr/bin/env bash
# Installs what gpu-style needs on a Debian/Ubuntu machine: a Vulkan loader and, only where no
# Vulkan driver is present, Mesa's lavapipe (software Vulkan); and, for the tests, the real CMU
# BVH clips of Debian's assimp-testmodels and chromium for the viewer's browser test (both
# optional: their absence never fails the install).
# Idempotent: a machine that has both returns at once.
#
# lavapipe comes from bookworm-backports (Mesa 25, 3-4x faster than bookworm's Mesa 22.3 on our
# matmul probes) when that suite is reachable, else from the stock suite. The backports source is
# derived from the machine's own first deb822 stanza, so no archive address is written here.
set -euo pipefail

have_vulkan_icd() {
  local d
  for d in /usr/share/vulkan/icd.d /etc/vulkan/icd.d /usr/local/share/vulkan/icd.d; do
    if compgen -G "$d/*.json" >/dev/null 2>&1; then return 0; fi
  done
  return 1
}

have_loader() {
  ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1'
}

CMU_DIR=/usr/share/assimp/models/BVH
install_test_clips() {
  [ -d "$CMU_DIR" ] && return 0
  command -v apt-get >/dev/null 2>&1 || return 0
  local sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  if $sudo apt-get install -y -qq assimp-testmodels >/dev/null 2>&1 \
     || { $sudo apt-get update -qq >/dev/null 2>&1 && $sudo apt-get install -y -qq assimp-testmodels >/dev/null 2>&1; }; then
    echo "install-deps: installed assimp-testmodels (CMU BVH clips for the tests)"
  else
    echo "install-deps: assimp-testmodels is unavailable; the CMU checks will not run"
  fi
}

# Debian's chromium, for the viewer's browser test (optional: its absence never fails the install)
install_browser() {
  command -v chromium >/dev/null 2>&1 && return 0
  command -v apt-get >/dev/null 2>&1 || return 0
  local sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  if $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1 \
     || { $sudo apt-get update -qq >/dev/null 2>&1 && $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1; }; then
    echo "install-deps: installed chromium (the viewer's browser test)"
  else
    echo "install-deps: chromium is unavailable; the viewer's browser test will not run"
  fi
}

if have_vulkan_icd && have_loader; then
  echo "install-deps: a Vulkan driver is already installed"
  install_test_clips
  install_browser
  exit 0
fi

if ! command -v apt-get >/dev/null 2>&1; then
  echo "install-deps: no Vulkan driver found and no apt-get here; install your GPU's Vulkan driver," \
       "or Mesa's lavapipe (package mesa-vulkan-drivers), then retry" >&2
  exit 1
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive

# Enable bookworm-backports by copying the first stanza of debian.sources with another Suites line.
src=/etc/apt/sources.list.d/debian.sources
bpo=/etc/apt/sources.list.d/gpu-style-backports.sources
if [ -f "$src" ] && grep -q '^Suites:.*bookworm' "$src" && [ ! -f "$bpo" ]; then
  awk 'BEGIN{s=0} /^[[:space:]]*$/{if(s) exit} {s=1; if ($1=="Suites:") print "Suites: bookworm-backports"; else print}' "$src" \
    | $SUDO tee "$bpo" >/dev/null
fi

$SUDO apt-get update -qq || true
if [ -f "$bpo" ] && $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1; then
  echo "install-deps: installed lavapipe from bookworm-backports"
else
  $SUDO apt-get install -y -qq mesa-vulkan-drivers libvulkan1
  echo "install-deps: installed lavapipe from the stock suite"
fi

if ! have_vulkan_icd; then
  echo "install-deps: mesa-vulkan-drivers installed but no Vulkan ICD file appeared" >&2
  exit 1
fi
install_test_clips
install_browser
