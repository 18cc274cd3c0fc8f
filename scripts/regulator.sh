#!/usr/bin/env bash
# Seed b's studies of the thrust regulator (cases/thrust_regulator.toml), the figures of docs/networks.md:
#   bash scripts/regulator.sh [OUT_DIR]     (default docs/gallery; the threshold study takes tens of minutes)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh >/dev/null
set +u
out=${1:-docs/gallery}
tmp=$(mktemp -d)
v=cases/thrust_regulator.toml
valvelut regulator --valve $v --characteristic --hysteresis --input-transient --plots "$tmp" --out "$tmp/regulator.json"
valvelut regulator --valve $v --tradeoff --map --frictions 6,12,16,20,24,30,45 --dampings 5,20,80,320 --plots "$tmp" --out "$tmp/tradeoff.json"
valvelut regulator --valve $v --threshold --friction-range 12,24 --plots "$tmp" --out "$tmp/threshold.json"
valvelut network --valve $v --plot "$tmp/network.png" > /dev/null
mkdir -p "$out"
for f in "$tmp"/*.png "$tmp"/*.json; do cp "$f" "$out/regulator_$(basename "$f")"; done
rm -rf "$tmp"
echo "regulator studies written to $out/regulator_*"
