#!/bin/bash
# Equal-time check of the final gather at 256x256 on the held-out scenes:
# default at 2N spp against --gather at N spp, one seed.
export XDG_RUNTIME_DIR=/tmp
B=target/release/pipecast
cd /work/main
for spec in "scenes/cornell-box.gltf:8:cornell-box-8f964aafda58ed35" "scenes/suite/05-still-life.gltf:8:05-still-life-dbca845910a2766e" "scenes/suite/08-boxes.gltf:8:08-boxes-4f3098bd77e06447" "scenes/suite/11-complicated-shadow.gltf:2:11-complicated-shadow-ad93ddb191064898"; do
  IFS=: read scene depth ref <<< "$spec"
  for run in "default:32:" "default:64:" "default:128:" "gather:16:--gather" "gather:32:--gather" "gather:64:--gather"; do
    IFS=: read name spp flag <<< "$run"
    line=$($B render $scene --method pipe --width 256 --height 256 --spp $spp --depth $depth --seed 1 $flag --reference bench/references/$ref.exr -o /tmp/gh.exr --no-png 2>&1 | grep -E "error against|pipe 256x256")
    secs=$(echo "$line" | grep -oE "in [0-9.]+ s" | head -1)
    err=$(echo "$line" | grep -oE "l2_rgb [0-9.e+-]+|rel_mse [0-9.e+-]+" | tr '\n' ' ')
    echo "$(basename $scene) $name $spp spp: $secs $err"
  done
done
