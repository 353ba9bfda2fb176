#!/usr/bin/env bash
# Installs what the project needs from Debian's archive (idempotent; root or sudo).
set -euo pipefail
packages=(build-essential cmake ninja-build libeigen3-dev doctest-dev libbenchmark-dev libbenchmark-tools
          libcli11-dev libtomlplusplus-dev nlohmann-json3-dev zlib1g-dev python3 python3-matplotlib python3-scipy xz-utils lammps openmpi-bin)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo_cmd=""
  [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  echo "installing: ${missing[*]}"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${missing[@]}" >/dev/null
fi
