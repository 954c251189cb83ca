#!/bin/bash
# Suite scenes 2, 5 and 7 at the defaults (128x128, ladder 1 to 256 spp, one repeat, no grid
# sweep, no auto), before (cf412cb: batches) and after (one graph), alternating scene by scene.
export XDG_RUNTIME_DIR=/tmp
cd /work/main
out=/work/main/bench/results/lavapipe-llvmpipe-one-graph-suite
for n in 2 5 7; do
  for v in base new; do
    [ $v = base ] && name=before || name=after
    echo "== scene $n $name $(date +%T)"
    /tmp/sb/$v bench --scenes $n --repeats 1 --grid-sweep 0 --auto-spp 0 --reference-spp 2048 -o $out/$name-scene-$n -q 2>&1 | tail -3
  done
done
echo "done $(date +%T)"
