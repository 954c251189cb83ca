#!/bin/bash
# The resolve with one call of the walk (one-site: the commit after
# 347a8f5) against two (new2), alternating: 256x256, 16 spp (3 rounds) and
# 64 spp (2 rounds), Cornell box, defaults.
export XDG_RUNTIME_DIR=/tmp
cd /tmp/lg
for spp in 16 64; do for rep in 1 2 3; do
  [ $spp = 64 ] && [ $rep = 3 ] && continue
  for b in new2 one-site; do
    echo "== $b $spp spp"; ./$b render --method pipe --width 256 --height 256 --spp $spp -o g-$b-$spp.exr --no-png --stats 2>&1 | grep -E "pipe [0-9]+x|GPU time"
  done
done; done
for spp in 16 64; do echo "-- g-one-site-$spp against g-new2-$spp"; ./new2 compare g-one-site-$spp.exr g-new2-$spp.exr | grep -E "l2_rgb|rel_mse"; done
