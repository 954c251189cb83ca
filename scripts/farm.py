#!/usr/bin/env python3
"""Renders one pipecast render in pieces on a Ray cluster and merges them.

    ray start --head --resources='{"vulkan": 1}'
    python3 scripts/farm.py --pieces 4 -- render --spp 256 -o render.exr

splits the render's samples into PIECES ranges (`render --sample-offset S
--spp N --total-spp T`, each even but the last), and with `--tiles CxR` its
image into C columns by R rows of tiles (`render --crop X0,Y0,X1,Y1`; the
render's --width and --height given), each tile rendered in PIECES sample
ranges, submits each piece as a Ray task
that needs one unit of the custom `vulkan` resource (so only workers that
declared a device take it: `ray start --resources='{"vulkan": 1}'`), gathers
the pieces' EXRs, merges them with `pipecast merge`, and prints what ran
where (`--plan` prints the pieces' commands instead). A task whose render fails, or whose worker dies, is retried by Ray
(`--retries`, default 2); a piece that still fails stops the farm with its
error and nothing is merged.

`-- bench --scenes 1,2,... [flags] -o DIR` runs `pipecast bench` split by
scene instead: one task a scene, each writing DIR/scene-N/ (its results
and summary), collected under DIR.

The scene file (and an --env image) travel with each task, so workers need
only the pipecast binary at the path --pipecast gives (default: `pipecast`
on the PATH, else this checkout's target/release/pipecast). On a cluster of
several machines: `ray start --head` on one, `ray start --address HEAD:6379
--resources='{"vulkan": 1}'` on each machine with a device, and --address
HEAD:6379 here; `--local N` instead starts a cluster of this machine alone
for the farm's run, N pieces at a time, and stops it at the end.
Requirements: scripts/requirements-farm.txt.
"""
import argparse
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def default_binary():
    found = shutil.which("pipecast")
    return found or str(ROOT / "target" / "release" / "pipecast")


def flag_value(args, names, default=None):
    """The value of the first of `names` in `args` (`--spp 8` or `--spp=8`)."""
    for i, a in enumerate(args):
        for n in names:
            if a == n and i + 1 < len(args):
                return args[i + 1]
            if a.startswith(n + "="):
                return a[len(n) + 1:]
    return default


def without(args, names):
    """`args` without the flags `names` and their values."""
    out, skip = [], False
    for a in args:
        if skip:
            skip = False
        elif a in names:
            skip = True
        elif not any(a.startswith(n + "=") for n in names):
            out.append(a)
    return out


def split_samples(spp, pieces):
    """`pieces` ranges (first, count) covering 0 .. spp, as equal as they
    can be with every range but the last of an even length (pieces start
    at even samples); fewer where spp is too small for more."""
    pieces = max(1, min(pieces, (spp + 1) // 2))
    ranges, first = [], 0
    for k in range(pieces):
        left = spp - first
        count = left if k == pieces - 1 else max(2, 2 * round(left / (pieces - k) / 2))
        ranges.append((first, count))
        first += count
    return ranges


def split_tiles(width, height, tiles):
    """The windows (x0, y0, x1, y1) of `tiles` = (columns, rows) tiles of a
    `width` x `height` image, row by row, as equal as whole pixels allow."""
    columns, rows = tiles
    if columns > width or rows > height:
        raise SystemExit(f"farm.py: --tiles {columns}x{rows} is more tiles than the {width}x{height} image has pixels")
    xs = [k * width // columns for k in range(columns + 1)]
    ys = [k * height // rows for k in range(rows + 1)]
    return [(xs[i], ys[j], xs[i + 1], ys[j + 1]) for j in range(rows) for i in range(columns)]


def parse_tiles(text):
    """`CxR` as (columns, rows), each at least 1."""
    try:
        columns, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}': expected COLUMNSxROWS, as 2x2")
    if columns < 1 or rows < 1:
        raise argparse.ArgumentTypeError(f"'{text}': at least one column and one row")
    return columns, rows


def positional_scene(args):
    """The index of the render's scene argument, or None (the built-in box)."""
    takes_value = {"--spp", "--depth", "--width", "--height", "--seed", "--background", "--env", "--env-rotate",
                   "--env-strength", "--camera", "--rr", "--batch", "--time", "--target-error", "--exposure",
                   "--device", "--method", "--grid", "--cell-pixels", "--cell-growth", "--joint-normals",
                   "--jitter", "--camera-samples", "--short-segments", "--graph", "--memory", "--max-triangles",
                   "--sample-offset", "--total-spp", "--crop", "-o", "--output", "--png", "--progress-image",
                   "--reference"}
    i = 1  # args[0] is "render"
    while i < len(args):
        a = args[i]
        if a in takes_value:
            i += 2
            continue
        if not a.startswith("-"):
            return i
        i += 1
    return None


def files_of(scene):
    """The scene file and the files its .gltf names by relative URI
    (buffers and images), as (relative path, bytes)."""
    import json
    scene = Path(scene)
    try:
        out = [(scene.name, scene.read_bytes())]
        if scene.suffix.lower() == ".gltf":
            doc = json.loads(out[0][1])
            for item in doc.get("buffers", []) + doc.get("images", []):
                uri = item.get("uri", "")
                if uri and not uri.startswith("data:"):
                    out.append((uri, (scene.parent / uri).read_bytes()))
    except (OSError, ValueError) as e:
        raise SystemExit(f"farm.py: {scene}: cannot read the scene or a file it names: {e}")
    return out


def normal_priority():
    """Ray starts its workers at niceness 15, where a render beside any
    other work on the machine starved (a 4-spp piece took 20 s instead of
    1): the render asks for niceness 0, and keeps 15 where it may not."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, 0)
    except OSError:
        pass


def remote_task():
    """`run_piece` as a Ray task that needs one unit of `vulkan`."""
    import ray
    return ray.remote(resources={"vulkan": 1})(run_piece)


def run_piece(binary, args, files, output):
    """Runs `binary args` in a fresh folder holding `files`; returns where
    it ran, its seconds, its stderr and the bytes of `output`."""
    work = Path(tempfile.mkdtemp(prefix="pipecast-farm-"))
    try:
        for rel, data in files:
            target = work / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        start = time.time()
        done = subprocess.run([binary] + args, cwd=work, capture_output=True, text=True, preexec_fn=normal_priority)
        seconds = time.time() - start
        if done.returncode != 0:
            lines = done.stderr.strip().splitlines() or ["(no output)"]
            line = next((l for l in lines if "error:" in l), lines[-1])
            raise RuntimeError(f"{socket.gethostname()}: {line.strip()}")
        if output.endswith("/"):
            blobs = {str(p.relative_to(work / output)): p.read_bytes()
                     for p in (work / output).rglob("*") if p.is_file()}
        else:
            blobs = {output: (work / output).read_bytes()}
        import ray
        node = ray.get_runtime_context().get_node_id()
        return {"host": socket.gethostname(), "node": node[:12], "worker": os.getpid(), "seconds": seconds,
                "files": blobs}
    finally:
        shutil.rmtree(work, ignore_errors=True)


def plan(args, pieces, tiles=(1, 1)):
    """The pieces of the render `args` (`render [SCENE] [flags]`) in
    `pieces` sample ranges of each of `tiles` (columns, rows): the output,
    and each piece's (label, arguments, output) with the scene and the
    --env image as `args` name them."""
    if flag_value(args, ["--sample-offset", "--total-spp", "--crop"]) is not None:
        raise SystemExit("farm.py: the render's own --sample-offset, --total-spp or --crop: farm.py sets them for each piece")
    for flag in ("--reference", "--progress-image", "--png"):
        if flag_value(args, [flag]) is not None:
            raise SystemExit(f"farm.py: {flag} is not supported for a render in pieces")
    spp = int(flag_value(args, ["--spp"], "64"))
    output = flag_value(args, ["-o", "--output"], "render.exr")
    base = without(args, ["-o", "--output", "--spp"])
    windows = [None]
    if tiles != (1, 1):
        width, height = flag_value(args, ["--width"]), flag_value(args, ["--height"])
        if width is None or height is None:
            raise SystemExit("farm.py: --tiles needs the render's --width and --height")
        windows = split_tiles(int(width), int(height), tiles)
    out = []
    for window in windows:
        crop = [] if window is None else ["--crop", ",".join(map(str, window))]
        for first, count in split_samples(spp, pieces):
            name = f"piece-{len(out):03}.exr"
            piece = base + crop + ["--sample-offset", str(first), "--spp", str(count), "--total-spp", str(spp),
                                   "-o", name, "--no-png", "-q"]
            label = f"samples {first} to {first + count - 1}"
            if window is not None:
                label = f"tile {crop[1]}, {label}"
            out.append((label, piece, name))
    return output, out


def shipped(args):
    """`args` with the scene and the --env image renamed to the files a
    task carries, and those files as (name, bytes)."""
    args, files = list(args), []
    at = positional_scene(args)
    if at is not None:
        files = files_of(args[at])
        args[at] = files[0][0]
    env = flag_value(args, ["--env"])
    if env is not None:
        name = f"env/{Path(env).name}"
        try:
            files.append((name, Path(env).read_bytes()))
        except OSError as e:
            raise SystemExit(f"farm.py: --env {env}: cannot read: {e.strerror}")
        args = without(args, ["--env"]) + ["--env", name]
    return args, files


def render_pieces(opts, args):
    output, pieces = plan(args, opts.pieces, opts.tiles)
    remote = remote_task()
    tasks = []
    for label, piece_args, name in pieces:
        piece_args, files = shipped(piece_args)
        task = remote.options(max_retries=opts.retries, retry_exceptions=True)
        tasks.append(task.remote(opts.pipecast, piece_args, files, name))
    results = gather(tasks, [label for label, _, _ in pieces])
    with tempfile.TemporaryDirectory(prefix="pipecast-farm-") as tmp:
        names = []
        for result in results:
            for name, data in result["files"].items():
                (Path(tmp) / name).write_bytes(data)
                names.append(str(Path(tmp) / name))
        merged = subprocess.run([opts.pipecast, "merge", output] + names, capture_output=True, text=True)
        if merged.returncode != 0:
            raise SystemExit(merged.stderr.strip() or "farm.py: pipecast merge failed")
        print(merged.stderr.strip())


def bench_by_scene(opts, args):
    scenes = flag_value(args, ["--scenes"])
    if scenes is None:
        raise SystemExit("farm.py: bench needs --scenes N,M,...: one task a scene")
    out = Path(flag_value(args, ["-o", "--output"], "bench/results/farm"))
    base = without(args, ["-o", "--output", "--scenes"])
    # The bench reads its suite and references from this checkout: ship them.
    files = [(str(p.relative_to(ROOT)), p.read_bytes()) for d in ("scenes", "bench", "tests/data")
             for p in (ROOT / d).rglob("*")
             if p.is_file() and not {"results", "runs", "references"} & set(p.parts)]
    tasks, labels = [], []
    remote = remote_task()
    for n in scenes.split(","):
        task = remote.options(max_retries=opts.retries, retry_exceptions=True)
        tasks.append(task.remote(opts.pipecast, base + ["--scenes", n, "-o", f"scene-{n}/"], files, f"scene-{n}/"))
        labels.append(f"scene {n}")
    for label, result in zip(labels, gather(tasks, labels)):
        folder = out / label.replace(" ", "-")
        for name, data in result["files"].items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(data)
        print(f"{label}: {folder}")


def gather(tasks, labels):
    """Every task's result, with what ran where; stops at the first piece
    that failed after its retries."""
    import ray
    results = []
    for label, task in zip(labels, tasks):
        try:
            r = ray.get(task)
        except Exception as e:  # Ray's wrapping of the task's error, or of its worker's death
            cause = getattr(e, "cause", None) or e
            reason = str(cause).strip().splitlines()[-1] if str(cause).strip() else type(cause).__name__
            raise SystemExit(f"farm.py: {label} failed after its retries, nothing merged: {reason}")
        print(f"{label}: {r['host']} (node {r['node']}, worker {r['worker']}), {r['seconds']:.2f} s", file=sys.stderr)
        results.append(r)
    return results


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pieces", type=int, default=4, help="sample ranges to split a render into (default 4)")
    ap.add_argument("--tiles", type=parse_tiles, default=(1, 1), metavar="CxR",
                    help="split the image into C columns by R rows of tiles, each in --pieces sample ranges")
    ap.add_argument("--address", default=None, help="the Ray cluster (default: a running local one, or a new one)")
    ap.add_argument("--local", type=int, default=None, metavar="N",
                    help="start a cluster of this machine alone for this run, N pieces at a time, and stop it after")
    ap.add_argument("--retries", type=int, default=2, help="Ray retries of a failed piece (default 2)")
    ap.add_argument("--pipecast", default=default_binary(), help="the pipecast binary on the workers")
    ap.add_argument("--plan", action="store_true",
                    help="print each piece's pipecast command (one a line) and run nothing")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="-- render ... or -- bench ...")
    opts = ap.parse_args()
    args = opts.command[1:] if opts.command[:1] == ["--"] else opts.command
    if not args or args[0] not in ("render", "bench"):
        raise SystemExit("farm.py: give the command after --: render [SCENE] [flags] or bench --scenes ... [flags]")
    if opts.pieces < 1:
        raise SystemExit("farm.py: --pieces must be at least 1")
    if opts.plan:
        if args[0] != "render":
            raise SystemExit("farm.py: --plan shows a render's pieces")
        for _, piece_args, _ in plan(args, opts.pieces, opts.tiles)[1]:
            print(" ".join(piece_args))
        return
    import ray
    if opts.local is not None:
        if opts.address is not None or opts.local < 1:
            raise SystemExit("farm.py: --local N (at least 1) starts a cluster of its own: give it or --address")
        ray.init(address="local", num_cpus=opts.local, resources={"vulkan": opts.local}, include_dashboard=False,
                 log_to_driver=False)
    else:
        ray.init(address=opts.address, log_to_driver=False)
    if ray.cluster_resources().get("vulkan", 0) < 1:
        raise SystemExit("farm.py: no worker declares the vulkan resource: ray start --resources='{\"vulkan\": 1}'")
    if args[0] == "render":
        render_pieces(opts, args)
    else:
        bench_by_scene(opts, args)


if __name__ == "__main__":
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    main()
