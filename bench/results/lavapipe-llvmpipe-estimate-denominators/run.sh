#!/bin/sh
# per scene: path and pipe at 4, 16, 64 spp; prints variants and the measured rel_mse
cd /work/main
export XDG_RUNTIME_DIR=/tmp
for f in bench/references/*-*.txt; do
  cmd=$(cat $f); scene=$(echo $cmd | awk '{print $3}'); depth=$(echo $cmd | sed 's/.*--depth \([0-9]*\).*/\1/')
  echo "$cmd" | grep -q "128 --spp 2048" || continue
  ref=${f%.txt}.exr
  for m in path; do for spp in 4 16 64; do
    out=$(HACK_REF=$ref /tmp/pipecast-hden render $scene --width 128 --height 128 --spp $spp --depth $depth --seed 1 --method $m --reference $ref -o /tmp/hd.exr --no-png 2>&1)
    echo "$(basename $scene) $m $spp $(echo "$out" | grep HACK | tail -1) measured $(echo "$out" | grep -o 'rel_mse [0-9.e-]*$')"
  done; done
done
