#!/bin/bash
# The "done when" commands on the bundled Cornell box at 256x256
# (depth 8, --spp 4096 as the cap), against the 1024-spp path-traced
# reference of the held-out benchmark.
cd /work/main
REF=bench/references/cornell-box-8f964aafda58ed35.exr
for flag in "--target-error 1e-3" "--time 30"; do
  for m in path pipe auto; do
    echo "== pipecast render --method $m $flag --width 256 --height 256 --spp 4096 --seed 1"
    target/release/pipecast render --method $m $flag --width 256 --height 256 --spp 4096 --seed 1 -o /tmp/$m.exr --no-png --reference $REF 2>&1 | grep -v "^pipecast: [0-9]* triangles"
  done
done
