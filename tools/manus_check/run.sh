#!/bin/sh
# Builds the Manus reader check against yaml-cpp and writes its golden output for the Rust test.
# Setup: Debian's libyaml-cpp-dev (installed with apt-get when missing) and a C++ compiler.
# Usage: tools/manus_check/run.sh   (from the repository root)
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
fixtures="$root/crates/armcal-drivers/tests/fixtures/manus"
if [ ! -f /usr/include/yaml-cpp/yaml.h ]; then
    apt-get install -y libyaml-cpp-dev
fi
mkdir -p "$here/build"
c++ -std=c++11 -O2 -Wall -o "$here/build/manus_check" "$here/manus_check.cpp" -lyaml-cpp
"$here/build/manus_check" "$fixtures/manipulator.yaml" "$fixtures/manipulator_servos.yaml" \
    "$fixtures/ticks.csv" > "$fixtures/manus_check.json"
echo "wrote $fixtures/manus_check.json"
