#!/usr/bin/env bash
# The workspace's layering rules, read from `cargo tree -e normal` (what each
# crate links, dev-dependencies aside). ARCHITECTURE.md says why each holds.
# Exits 1, naming the crate and the dependency, when a crate links one it must not.
set -euo pipefail
cd "$(dirname "$0")/.."
fail=0
# forbid CRATE FEATURES DEP...: CRATE, built with FEATURES, links none of DEP.
forbid() {
  local crate=$1 features=$2
  shift 2
  local tree
  tree=$(cargo tree -e normal --locked -p "$crate" $features --prefix none --format '{p}' | awk '{print $1}' | sort -u)
  for dep in "$@"; do
    if grep -qx -- "$dep" <<<"$tree"; then
      echo "layering: $crate ${features:+($features) }links $dep, which it must not"
      fail=1
    fi
  done
}
ms=(moment-servo moment-servo-core moment-servo-vision moment-servo-workbench moment-servo-sim moment-servo-arm moment-servo-py)
heavy=(wgpu rapier3d rapier3d-urdf clap plotters mcap pyo3 ros2-client rustdds)
# The link sits next to a real arm: no other crate of the workspace, and
# nothing of images, parallelism or configuration files.
forbid moment-servo-link "" "${ms[@]}" image rayon toml yaml-rust2 roxmltree serde_json ros2-client rustdds
# The core is the method: no file formats beyond the network's JSON and the
# camera's TOML, no renderer, physics or command line.
forbid moment-servo-core "" moment-servo-vision moment-servo-workbench moment-servo-sim moment-servo-arm moment-servo-link \
  yaml-rust2 roxmltree csv "${heavy[@]}"
forbid moment-servo-vision "" moment-servo-workbench moment-servo-sim moment-servo-arm moment-servo-link "${heavy[@]}"
forbid moment-servo-workbench "" moment-servo-sim moment-servo-arm moment-servo-link "${heavy[@]}"
# The Python wheel links the simulator and never the arm link.
forbid moment-servo-sim "" moment-servo-arm moment-servo-link clap plotters pyo3 ros2-client rustdds
forbid moment-servo-py "" moment-servo moment-servo-arm moment-servo-link ros2-client rustdds
# A hardware-only binary carries no simulator or GPU.
forbid moment-servo "--no-default-features --features hardware" moment-servo-sim wgpu rapier3d ros2-client rustdds
# DDS only with the feature that asks for it: the default build links none.
forbid moment-servo "" ros2-client rustdds
[[ $fail == 0 ]] && echo "layering: every crate links only what it may"
exit $fail
