#!/bin/bash
# The lean graph against the one graph before it (bench/results/lavapipe-llvmpipe-lean-graph/).
# base: commit 83530f4 (segments keep every record, 16-byte runs, 48 bytes a path;
#       per-level joint sums); new: commit 1035265.
export XDG_RUNTIME_DIR=/tmp
cd /tmp/lg
S="--stats"
run() { echo "== $*"; /usr/bin/time -f "max RSS %M KiB" "$@" 2>&1 | grep -E "pipe [0-9]+x|GPU time|peak device|^ +(joints|records|edges|batches|graph_batches|graph_segment_bytes|graph_bytes_per_record|joint_runs_per_level|swept_one_by_one_because|table_slots|paths_per_batch):|note:|max RSS"; }
echo "# A. Cornell box 256x256, depth 8, adaptive grid (defaults), alternating, 2 rounds"
for spp in 16 64; do for rep in 1 2; do
  run ./base render --method pipe --width 256 --height 256 --spp $spp -o a-base-$spp.exr --no-png $S
  run ./new render --method pipe --width 256 --height 256 --spp $spp -o a-new-$spp.exr --no-png $S
done; done
for spp in 16 64; do echo "-- a-new-$spp against a-base-$spp"; ./new compare a-new-$spp.exr a-base-$spp.exr | grep -E "l2_rgb|rel_mse"; done
echo "# B. records, edges, joints, graph bytes at 256 spp (256x256)"
run ./new render --method pipe --width 256 --height 256 --spp 256 -o b-new-256.exr --no-png $S
echo "# C. 512x512, 64 spp, depth 8, adaptive and grid 256, 1 GiB; grid 256 also in 1200 MiB"
for g in adaptive 256; do
  run ./base render --method pipe --width 512 --height 512 --spp 64 --grid $g -o c-base-$g.exr --no-png $S
  run ./new render --method pipe --width 512 --height 512 --spp 64 --grid $g -o c-new-$g.exr --no-png $S
done
run ./new render --method pipe --width 512 --height 512 --spp 64 --grid 256 --memory 1200M -o c-new1200-256.exr --no-png $S
echo "-- c-new1200-256 against c-new-256 (one graph against 72 of 88 batches in it)"; ./new compare c-new1200-256.exr c-new-256.exr | grep -E "l2_rgb|rel_mse"
echo "# D. batch independence, 64x64, 16 spp: 1, 4 and 16 batches in one graph"
for b in 16 4 1; do ./new render --method pipe --width 64 --height 64 --spp 16 --batch $b -o d-$b.exr --no-png -q 2>&1; done
for b in 4 1; do echo "-- d-$b against d-16"; ./new compare d-$b.exr d-16.exr | grep -E "l2_rgb|rel_mse"; done
