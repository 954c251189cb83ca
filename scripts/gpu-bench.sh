#!/usr/bin/env bash
# The GPU benchmark: runs a pipecast binary built elsewhere on a machine
# with a real GPU (it builds nothing) and writes bench/results/<device>/:
#   cornell.log     the Cornell box at SIZE x SIZE, depth 8: s/spp and
#                   Mrays/s, both methods, then the traversal's statistics
#                   (a 4-spp render each with --stats's counting kernels)
#   scene-size.log  the Cornell room around a sphere of 10k to 10M
#                   triangles (scripts/make_scenes.py): BVH build, s/spp
#   bench/          `pipecast bench --quick` over the suite
#   manifest.txt    the commit, the commands and the machine
# Usage, from the repository root:
#   scripts/gpu-bench.sh [BINARY]          (default target/release/pipecast)
# Environment: SIZE (1024), PATH_SPP (64), PIPE_SPP (16), CURVE (the
# triangle counts, "10000 100000 1000000 2000000 5000000 10000000"),
# CURVE_SIZE (1024), CURVE_SPP (16), OUT (bench/results/<device>), and
# DEVICE (part of a `pipecast devices` name; by default pipecast's own
# choice: the first discrete GPU).
# It needs the Vulkan loader and the GPU's driver; where the loader is
# missing it unpacks .gl/*.deb (brought beside the binary: see
# docs/performance.md) or installs libvulkan1 with apt-get.
set -euo pipefail
bin=$(realpath "${1:-target/release/pipecast}")
cd "$(dirname "$0")/.."
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"

if ! ldconfig -p | grep -q libvulkan.so.1; then
  if compgen -G ".gl/*.deb" >/dev/null; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
  else
    apt-get update && apt-get install -y libvulkan1
  fi
fi

dev=(); [ -n "${DEVICE:-}" ] && dev=(--device "$DEVICE")
"$bin" devices
# The device's name as pipecast picks it: the first matching DEVICE, else
# the first discrete GPU, else the first device.
list=$("$bin" devices | grep -E '^[0-9]+: ')
pick=$(echo "$list" | grep -F -- "${DEVICE:-(discrete GPU)}" | head -1 || true)
name=$(echo "${pick:-$(echo "$list" | head -1)}" | sed -E 's/^[0-9]+: //; s/ \([^()]*\)$//')
slug=$(echo "$name" | tr 'A-Z' 'a-z' | tr -cs 'a-z0-9' '-' | sed 's/-$//')
out="${OUT:-bench/results/$slug}"
mkdir -p "$out"
size="${SIZE:-1024}"
{
  echo "commit: $(git rev-parse HEAD 2>/dev/null || echo unknown)"
  echo "binary: $bin"
  echo "device: $name"
  echo "machine: $(uname -srm), $(nproc) cores"
  echo "date: $(date -u +%FT%TZ)"
  echo "command: SIZE=$size PATH_SPP=${PATH_SPP:-64} PIPE_SPP=${PIPE_SPP:-16} scripts/gpu-bench.sh"
} >"$out/manifest.txt"

render() { "$bin" render "$@" "${dev[@]}" -o "$out/last.exr"; }

# The timed renders run the normal kernels; --stats's counting kernels
# run apart, at a few samples, for the traversal's statistics.
{
  echo "# Cornell box, ${size}x${size}, depth 8"
  cornell=(--width "$size" --height "$size" --depth 8)
  render "${cornell[@]}" --spp "${PATH_SPP:-64}" 2>&1
  render "${cornell[@]}" --method pipe --spp "${PIPE_SPP:-16}" 2>&1
  echo "# the same, with --stats (counting kernels: not timed)"
  render "${cornell[@]}" --spp 4 --stats 2>&1
  render "${cornell[@]}" --method pipe --spp 4 --stats 2>&1
} | tee "$out/cornell.log"

scenes=$(mktemp -d)
trap 'rm -rf "$scenes"' EXIT
for n in ${CURVE:-10000 100000 1000000 2000000 5000000 10000000}; do
  python3 scripts/make_scenes.py --dense-sphere "$scenes/sphere.gltf" "$n"
  echo "# the Cornell room with a sphere of about $n triangles"
  render "$scenes/sphere.gltf" --width "${CURVE_SIZE:-$size}" --height "${CURVE_SIZE:-$size}" \
    --spp "${CURVE_SPP:-16}" --depth 8 --memory "${CURVE_MEMORY:-8G}" 2>&1 || echo "failed: $n triangles"
done | tee "$out/scene-size.log"

"$bin" bench --quick "${dev[@]}" -o "$out/bench" --references "$scenes/references" | tee "$out/bench.log"
rm -f "$out/last.exr" "$out/last.png"
echo "gpu-bench: wrote $out"
