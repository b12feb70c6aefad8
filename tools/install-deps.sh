#!/usr/bin/env bash
# Installs every Debian 12 package geoloc needs to build, test and run. Idempotent: packages that are already
# installed are skipped. Runs apt-get as root, or through sudo when not root; fails with a clear message elsewhere.
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config ccache git
  # core maths and optimisation
  libeigen3-dev libceres-dev libflann-dev
  # geodesy
  libgeographiclib-dev libproj-dev proj-bin proj-data
  # point clouds and computational geometry (mapping/ only)
  libpcl-dev libcgal-dev
  # images and features
  libopencv-dev libopencv-contrib-dev libexiv2-dev
  # ray casting (synthetic scanner and renderer, keypoint ray casting)
  libembree-dev
  # GIS and storage
  libgdal-dev gdal-bin libsqlite3-dev sqlite3 libcairo2-dev libssl-dev
  # SfM peer and its CLI
  colmap
  # command line, JSON
  libcli11-dev nlohmann-json3-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev libimage-exiftool-perl
  # batch over several hosts (examples/batch, the shard test)
  parallel
)

if [ ! -r /etc/debian_version ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "install-deps.sh: this script needs Debian 12 (bookworm) with apt-get; install the packages listed in" \
       "tools/install-deps.sh by hand on other systems" >&2
  exit 1
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps.sh: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
  SUDO=()
elif command -v sudo >/dev/null 2>&1; then
  SUDO=(sudo)
else
  echo "install-deps.sh: not root and no sudo; run as root: apt-get install ${missing[*]}" >&2
  exit 1
fi

echo "install-deps.sh: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get update -qq
"${SUDO[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps.sh: done"
