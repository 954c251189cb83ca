#!/bin/bash
# $1: binary. Scene 2 at 128x128: pipe with a target and a time budget (fixed cells), and auto with a target.
S=scenes/suite/02-diffuse-spheres.gltf
for i in 1 2; do
$1 render $S --method pipe --cell-pixels 2.48 --spp 512 --target-error 5.94e-4 --width 128 --height 128 --seed 1 -o /tmp/sb.exr --no-png --stats 2>&1 | grep -E "pipe 128x128|peak device" | sed 's/ -> .*//' | tr '\n' ' '; echo
$1 render $S --method pipe --cell-pixels 2.48 --spp 512 --time 3 --width 128 --height 128 --seed 1 -o /tmp/sb.exr --no-png 2>&1 | grep -E "pipe 128x128" | sed 's/ -> .*//'
$1 render $S --method auto --spp 512 --target-error 5.94e-4 --width 128 --height 128 --seed 1 -o /tmp/sb.exr --no-png 2>&1 | grep -E "spp in|128x128" | sed 's/ -> .*//' | cut -c1-110
done
