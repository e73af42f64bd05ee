#!/usr/bin/env bash
# Installs what crane3d needs on Debian 12, idempotently: nothing is fetched when it is
# already there. Sourced by demo.sh and test.sh; safe to run on its own.
set -euo pipefail

APT_PACKAGES=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev          # the core's only dependency
  libsundials-dev        # CVODES (pulls ~160 packages)
  catch2                 # unit tests (v2)
  libbenchmark-dev       # Google Benchmark
  clang-format
  valgrind               # leak check of the integration tests
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
