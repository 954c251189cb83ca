#!/bin/bash
# Pipe casting's bias estimate at few spp (the 64x64 Cornell box, cells of
# 3 pixels, 8 seeds; and 64 spp for its bias), at odd spp on suite scene 1
# (cells of 3 pixels) and at 3 and 4 spp on suite scene 2 (cells of 1.54).
B=${1:-target/release/pipecast}
est() { $B render "$@" -o /tmp/x.exr --no-png 2>&1 | grep -E "estimated|against" | sed -E 's/.*rel_mse ([0-9.e-]+) \(variance ([0-9.e-]+), bias ([-0-9.e]+) \+- ([0-9.e-]+).*/est \1 var \2 bias \3 +- \4/; s/.*error against the reference.*rel_mse ([0-9.e-]+).*/measured \1/' | tr '\n' ' '; echo; }
for spp in 2 4 6 64; do for seed in 1 2 3 4 5 6 7 8; do [ $spp = 64 ] && [ $seed -gt 2 ] && continue
  echo -n "cornell 64x64 cells 3 spp $spp seed $seed: "; est --method pipe --cell-pixels 3 --spp $spp --seed $seed --width 64 --height 64 --reference tests/data/cornell-box-mitsuba-64.exr; done; done
for spp in 3 4 5 7; do for seed in 1 2; do
  echo -n "scene 1 128x128 cells 3 spp $spp seed $seed: "; est scenes/suite/01-red-room-mirror.gltf --method pipe --cell-pixels 3 --spp $spp --seed $seed --width 128 --height 128 --reference bench/references/01-red-room-mirror-0de00ad3a5be6a56.exr; done; done
for spp in 3 4; do
  echo -n "scene 2 128x128 cells 1.54 spp $spp seed 1: "; est scenes/suite/02-diffuse-spheres.gltf --method pipe --cell-pixels 1.54 --spp $spp --seed 1 --width 128 --height 128 --reference bench/references/02-diffuse-spheres-0cdfd539f9a5039d.exr; done
