#!/bin/bash
# After the fallback that reads the graph's sums back level by level and
# batch buffers of whole samples (new2: the commit after 91c1a6b).
export XDG_RUNTIME_DIR=/tmp
cd /tmp/lg
S="--stats"
run() { echo "== $*"; /usr/bin/time -f "max RSS %M KiB" "$@" 2>&1 | grep -E "pipe [0-9]+x|GPU time|peak device|^ +(joints|records|edges|batches|graph_batches|graph_segment_bytes|graph_bytes_per_record|joint_runs_per_level|swept_one_by_one_because|table_slots|paths_per_batch):|note:|max RSS"; }
echo "# E. 512x512, 64 spp, depth 8: adaptive in 1 GiB; grid 256 in 1 GiB and 1200 MiB"
run ./new2 render --method pipe --width 512 --height 512 --spp 64 -o e-adaptive.exr --no-png $S
run ./new2 render --method pipe --width 512 --height 512 --spp 64 --grid 256 -o e-256.exr --no-png $S
run ./new2 render --method pipe --width 512 --height 512 --spp 64 --grid 256 --memory 1200M -o e-256-1200.exr --no-png $S
echo "-- e-adaptive against c-new-adaptive (the same one graph, commit 1035265)"; ./new2 compare e-adaptive.exr c-new-adaptive.exr | grep -E "l2_rgb|rel_mse"
echo "# F. 256x256, 256 spp (61 M records)"
run ./new2 render --method pipe --width 256 --height 256 --spp 256 -o f-256.exr --no-png $S
