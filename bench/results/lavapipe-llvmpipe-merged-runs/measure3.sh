#!/bin/sh
# Where the rest of the render would not fit even merged, the batches are
# not made smaller (they would only put the fallback off): 64x64, 128 spp,
# 16 MiB, the default grid; base (ac82a0c) against new, alternating.
set -e
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
r() { echo "== $*"; "$@" --no-png --stats 2>&1 | grep -E "pipe |note|peak|    batches|graph_batches|graph_comp|shrinks"; }
for i in 1 2; do for b in base new; do r ./$b render --method pipe --width 64 --height 64 --spp 128 --memory 16M -o d-$b.exr; done; done
