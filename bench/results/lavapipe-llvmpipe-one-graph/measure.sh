#!/bin/bash
# One graph of all samples against batches (bench/results/lavapipe-llvmpipe-one-graph/).
# base: commit cf412cb (every batch swept and resolved on its own);
# new: this commit (--graph whole by default; --graph batches);
# stepped: commit 2748ee1 (whole graph also for --time, swept again at every step).
export XDG_RUNTIME_DIR=/tmp
cd /tmp/og
S="--stats"
run() { echo "== $*"; "$@" 2>&1 | grep -E "pipe [0-9]+x|GPU time|peak device|^ +(joints|records|edges|batches|graph_batches|graph_segment_bytes|joint_runs_per_level|swept_one_by_one_because|table_slots):|note:"; }
echo "# A. Cornell box 256x256, depth 8, adaptive grid (defaults), alternating, 2 rounds"
for spp in 16 64; do for rep in 1 2; do
  run ./base render --method pipe --width 256 --height 256 --spp $spp -o a-base-$spp.exr $S
  run ./new render --method pipe --width 256 --height 256 --spp $spp -o a-new-$spp.exr $S
  run ./new render --method pipe --width 256 --height 256 --spp $spp --graph batches -o a-batches-$spp.exr $S
done; done
echo "# B. records, edges, joints at 256 spp (one graph)"
run ./new render --method pipe --width 256 --height 256 --spp 256 -o b-new-256.exr $S
echo "# C. 512x512, 64 spp, depth 8, grid 256 and adaptive"
for g in 256 adaptive; do
  run ./base render --method pipe --width 512 --height 512 --spp 64 --grid $g -o c-base-$g.exr $S
  run ./new render --method pipe --width 512 --height 512 --spp 64 --grid $g -o c-new-$g.exr $S
  run ./new render --method pipe --width 512 --height 512 --spp 64 --grid $g --memory 2G -o c-new2g-$g.exr $S
done
echo "# D. batch independence, 64x64, 16 spp: 1, 4 and 16 batches, whole and batches"
for g in whole batches; do for b in 16 4 1; do
  ./new render --method pipe --width 64 --height 64 --spp 16 --batch $b --graph $g -o d-$g-$b.exr -q 2>&1
done; done
for f in whole-4 whole-1 batches-16 batches-4 batches-1; do echo "-- d-$f against d-whole-16"; ./new compare d-$f.exr d-whole-16.exr | grep -E "l2_rgb|rel_mse"; done
echo "# E. --time 2, 64x64, --spp 256: stepped whole graph (2748ee1) against batches (new), alternating"
for rep in 1 2; do
  run ./stepped render --method pipe --width 64 --height 64 --spp 256 --time 2 -o e-stepped.exr $S
  run ./new render --method pipe --width 64 --height 64 --spp 256 --time 2 -o e-new.exr $S
done
echo "# F. previews: 128x128, 64 spp, --batch 2 (32 batches), with and without --progress-image"
for rep in 1 2; do
  run ./new render --method pipe --width 128 --height 128 --spp 64 --batch 2 --progress-image f-prog.exr -o f-with.exr $S
  run ./new render --method pipe --width 128 --height 128 --spp 64 --batch 2 -o f-without.exr $S
done
./new compare f-with.exr f-without.exr | grep rel_mse
