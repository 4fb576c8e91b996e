#!/usr/bin/env bash
# Regenerates the fuzz seed corpus (small valid files, a few KB each) with the `tt` binary:
#   cargo build --release -p tt-cli && bash fuzz/make-seeds.sh target/release/tt
set -euo pipefail
tt=${1:-target/release/tt}
here=$(cd "$(dirname "$0")" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf 'view 0 0\nview 40 30\nview 40 150\nlight 0 0\nlight 50 90\nlight 50 250\n' > "$tmp/dirs.txt"
c=$here/corpus
"$tt" synth coins "$tmp/png" --res 4 --directions "$tmp/dirs.txt" --naming utia -q
"$tt" synth coins "$tmp/png16" --res 4 --directions "$tmp/dirs.txt" --format png16 --naming utia -q
"$tt" synth coins "$tmp/jpg" --res 8 --directions "$tmp/dirs.txt" --format jpg --naming utia -q
"$tt" synth coins "$tmp/exr" --res 4 --directions "$tmp/dirs.txt" --format exr --naming utia -q
# PIZ seeds: 24 lines are one block; 40 lines are two, which the decoder takes as a pair.
"$tt" synth coins "$tmp/exr24" --res 24 --directions "$tmp/dirs.txt" --format exr --naming utia -q
"$tt" synth coins "$tmp/exr40" --res 40 --directions "$tmp/dirs.txt" --format exr --naming utia -q
"$tt" fit "$tmp/png" -o "$c/model_file/full.safetensors" -q
"$tt" fit "$tmp/png" -o "$c/model_file/f16-rank2.safetensors" --illum-rank 2 --view-rank 2 --f16 -q
# The manifest harness provides empty files i0.png … i15.png: rename the rows' files to those.
awk -F, 'NR == 1 { print; next } { $1 = "i" (NR - 2) ".png"; print }' OFS=, "$tmp/png/manifest.csv" > "$c/manifest/synth.csv"
printf 'file,theta_v,phi_v,theta_l,phi_l\n"i0.png", 10 ,0,0,0\ni1.png,10,0,20.5,-90\n' > "$c/manifest/quoted.csv"
pick() { find "$1" -name "$2" | sort | sed -n 1p; }
cp "$(pick "$tmp/png" '*.png')" "$c/image/rgb8.png"
cp "$(pick "$tmp/png16" '*.png')" "$c/image/rgb16.png"
cp "$(pick "$tmp/jpg" '*.jpg')" "$c/image/rgb.jpg"
cp "$(pick "$tmp/exr" '*.exr')" "$c/image/rgb.exr"
cp "$(pick "$tmp/exr24" '*.exr')" "$c/image/piz-half-24.exr"
cp "$(pick "$tmp/exr40" '*.exr')" "$c/image/piz-half-40.exr"
find "$tmp/png" -name "*.png" -printf "%f\n" | sort | sed -n "1,4s/\.png$//p" > "$tmp/stems"
i=0
while read -r stem; do printf '%s' "$stem" > "$c/names/utia-$i"; i=$((i + 1)); done < "$tmp/stems"
printf '00008 tl000 pl000 tv030 pv030' > "$c/names/ubo"
printf 'PV060-TL012.5-pl090-Tv030' > "$c/names/mixed"
