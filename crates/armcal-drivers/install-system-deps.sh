#!/usr/bin/env bash
# System packages for armcal-drivers' optional `camera` feature (nokhwa's V4L2 bindings run bindgen).
# The default build needs none of these.
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
$SUDO apt-get update
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends libclang-dev clang
