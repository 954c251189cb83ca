#!/bin/sh
# The final build (merged runs, smaller last batches, no fallback staging
# where the host reads the sums in place) against the build before
# (ac82a0c), alternating. Run from a scratch folder holding ./base and ./new.
set -e
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
r() { echo "== $*"; /usr/bin/time -f "max RSS %M KiB" "$@" --no-png --stats 2>&1 | grep -E "pipe |note|GPU time|peak|joints:|records:|edges:|table_slots|batches|graph_|because|joint_runs|shrinks|RSS"; }
echo "# A. 512x512, 64 spp, depth 8, grid 256, 1 GiB"
for b in new base; do r ./$b render --method pipe --width 512 --height 512 --spp 64 --grid 256 -o a-$b.exr; done
echo "-- a-new against a-base"; ./new compare a-new.exr a-base.exr
echo "# B. 64x64, 64 spp, grid 32, 17 MiB (and 64 MiB: one batch-sized graph, no merge)"
for b in base new; do r ./$b render --method pipe --width 64 --height 64 --spp 64 --grid 32 --memory 17M -o b-$b.exr; done
r ./new render --method pipe --width 64 --height 64 --spp 64 --grid 32 --memory 64M -o b-64.exr
echo "-- b-new against b-64"; ./new compare b-new.exr b-64.exr
echo "-- b-base against b-64 (the fallback)"; ./new compare b-base.exr b-64.exr
echo "# C. 512x512, 64 spp, depth 8, adaptive (default), 1 GiB"
for b in base new; do r ./$b render --method pipe --width 512 --height 512 --spp 64 -o c-$b.exr; done
echo "-- c-new against c-base"; ./new compare c-new.exr c-base.exr
