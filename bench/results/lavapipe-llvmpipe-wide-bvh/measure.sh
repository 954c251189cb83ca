#!/usr/bin/env bash
# The measurements of docs/performance.md "The ray core", before and after
# the wide BVH, the two binaries alternating:
#   measure.sh BEFORE AFTER SCENES > measure.log
# BEFORE and AFTER are pipecast binaries; SCENES holds sN.gltf for N in
# CURVE, made by `python3 scripts/make_scenes.py --dense-sphere SCENES/sN.gltf N`
# (s2000000.gltf without N: the 2,002,012-triangle scene). Run from the
# repository root, with Mitsuba 3 installed (pip install mitsuba==3.9.1)
# and DRJIT_LIBLLVM_PATH naming an LLVM it can load (Debian's libllvm19).
set -u
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
before=$1 after=$2 scenes=$3
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
run() { "$@" -o "$out/m.exr" 2>&1 | grep -E "^pipecast: (path|pipe) |BVH of|error:|traversal|camera:|bounce:|shadow:|GPU time"; }
# The GPU seconds per pass from the last render's EXR header (without
# --stats, whose kernels count the traversal).
passes() {
  python3 - "$out/m.exr" <<'PY'
import struct, sys
d = open(sys.argv[1], "rb").read()
i, out = 8, []
while d[i] != 0:
    name, _, rest = d[i:].partition(b"\0"); typ, _, rest = rest.partition(b"\0")
    size = struct.unpack("<i", rest[:4])[0]
    value = rest[4:4 + size]
    if name.startswith(b"pipecast:gpu_seconds_"):
        out.append(f"{name[21:].decode()} {value.decode()}")
    i += len(name) + len(typ) + 6 + size
print("  passes:", ", ".join(out))
PY
}
echo "# Cornell box, 256x256, depth 8: whole-process seconds at 64 and 256 spp, Mitsuba 3 llvm_ad_rgb"
echo "# (scripts/mitsuba_reference.py, DRJIT_LIBLLVM_PATH set), BEFORE and AFTER (3 rounds)"
for r in 1 2 3; do
  for spp in 64 256; do
    /usr/bin/time -f "mitsuba $spp spp: %e s" python3 scripts/mitsuba_reference.py scenes/cornell-box.gltf \
      "$out/mi.exr" --size 256 --spp $spp --depth 8 --variant llvm_ad_rgb 2>&1 | tail -1
    for b in "$before" "$after"; do
      /usr/bin/time -f "$b $spp spp: %e s" "$b" render --width 256 --height 256 --spp $spp --depth 8 \
        -o "$out/m.exr" 2>&1 | tail -1
    done
  done
done
echo "# Cornell box, 256x256, depth 8, path tracer, 32 spp (4 rounds)"
for r in 1 2 3 4; do for b in "$before" "$after"; do
  echo "## $b"; run "$b" render --width 256 --height 256 --spp 32 --depth 8
done; done
echo "# Cornell box, 256x256, depth 8, pipe casting, 16 spp (2 rounds)"
for r in 1 2; do for b in "$before" "$after"; do
  echo "## $b"; run "$b" render --method pipe --width 256 --height 256 --spp 16 --depth 8; passes
done; done
echo "# The Cornell room around a sphere: 256x256, 8 spp, depth 8 (2 rounds), then the traversal's counts"
for n in ${CURVE:-10000 100000 1000000 2000000 5000000 10000000}; do
  for r in 1 2; do for b in "$before" "$after"; do
    echo "## $b, $n triangles"; run "$b" render "$scenes/s$n.gltf" --width 256 --height 256 --spp 8 --depth 8 --memory 2G
  done; done
  echo "## $after, $n triangles, --stats"; run "$after" render "$scenes/s$n.gltf" --width 256 --height 256 --spp 8 --depth 8 --memory 2G --stats
done
echo "## $after, Cornell box, --stats"; run "$after" render --width 256 --height 256 --spp 8 --depth 8 --stats
echo "# Memory: pipe casting 512x512, 64 spp, grid 256, depth 8, the 1 GiB default budget (AFTER)"
"$after" render --method pipe --width 512 --height 512 --spp 64 --grid 256 --depth 8 --stats -o "$out/m.exr" 2>&1 |
  grep -E "^pipecast: pipe |peak device memory|graph_bytes|batches|graph_compactions|swept_one_by_one|graph_runs|records"
