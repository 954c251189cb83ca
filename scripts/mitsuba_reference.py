#!/usr/bin/env python3
"""Renders a pipecast glTF scene with Mitsuba 3, an independent renderer, to
make the reference image that tests/reference.rs compares against.

Only what pipecast's bundled scenes use is translated, with pipecast's
material mapping: triangle meshes (with their vertex normals) that are
Lambertian (two-sided), perfect mirrors (metallicFactor 1) or smooth glass
(KHR_materials_transmission 1, KHR_materials_ior), one-sided area emitters,
and a translated perspective camera. Usage (from the repository root):

    pip install mitsuba==3.9.1
    python3 scripts/mitsuba_reference.py scenes/cornell-box.gltf \
        tests/data/cornell-box-mitsuba-64.exr --size 64 --spp 32768 --depth 8
    python3 scripts/mitsuba_reference.py scenes/mirror-glass.gltf \
        tests/data/mirror-glass-mitsuba-64.exr --size 64 --spp 65536 --depth 8

The committed references were made with exactly these commands (scalar_rgb
variant, which needs no LLVM).
"""
import argparse
import base64
import json
import math
import struct
import tempfile
from pathlib import Path

import mitsuba as mi


def accessor(doc, blob, index):
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    comps = {"SCALAR": 1, "VEC3": 3}[acc["type"]]
    fmt = {5126: "f", 5125: "I", 5123: "H"}[acc["componentType"]]
    size = struct.calcsize(fmt) * comps
    stride = view.get("byteStride", size)
    base = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    out = [struct.unpack_from("<" + fmt * comps, blob, base + i * stride) for i in range(acc["count"])]
    return [o[0] for o in out] if comps == 1 else out


def node_matrix(node):
    if "matrix" in node or "rotation" in node or "scale" in node:
        raise SystemExit("only translated nodes are supported by this script")
    return node.get("translation", [0.0, 0.0, 0.0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("output")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--spp", type=int, default=16384)
    ap.add_argument("--depth", type=int, default=8)
    ap.add_argument("--variant", default="scalar_rgb")
    args = ap.parse_args()
    mi.set_variant(args.variant)

    doc = json.loads(Path(args.scene).read_text())
    uri = doc["buffers"][0]["uri"]
    blob = base64.b64decode(uri.split(",", 1)[1])
    scene = {"type": "scene", "integrator": {"type": "path", "max_depth": args.depth}}
    tmp = Path(tempfile.mkdtemp())
    for n, node in enumerate(doc["nodes"]):
        offset = node_matrix(node)
        if "camera" in node:
            cam = doc["cameras"][node["camera"]]["perspective"]
            scene["sensor"] = {
                "type": "perspective",
                "fov_axis": "y",
                "fov": math.degrees(cam["yfov"]),
                "to_world": mi.ScalarTransform4f().look_at(
                    origin=offset, target=[offset[0], offset[1], offset[2] - 1.0], up=[0, 1, 0]),
                "film": {"type": "hdrfilm", "width": args.size, "height": args.size,
                         "rfilter": {"type": "box"}, "pixel_format": "rgb"},
                "sampler": {"type": "independent", "sample_count": args.spp},
            }
        if "mesh" not in node:
            continue
        for p, prim in enumerate(doc["meshes"][node["mesh"]]["primitives"]):
            pos = accessor(doc, blob, prim["attributes"]["POSITION"])
            nor = accessor(doc, blob, prim["attributes"]["NORMAL"]) if "NORMAL" in prim["attributes"] else None
            idx = accessor(doc, blob, prim["indices"])
            ply = tmp / f"mesh{n}_{p}.ply"
            props = ["property float x", "property float y", "property float z"]
            if nor:
                props += ["property float nx", "property float ny", "property float nz"]
            lines = ["ply", "format ascii 1.0", f"element vertex {len(pos)}", *props,
                     f"element face {len(idx) // 3}", "property list uchar int vertex_indices", "end_header"]
            for i, (x, y, z) in enumerate(pos):
                v = f"{x + offset[0]} {y + offset[1]} {z + offset[2]}"
                lines.append(v + (" {} {} {}".format(*nor[i]) if nor else ""))
            lines += [f"3 {idx[i]} {idx[i + 1]} {idx[i + 2]}" for i in range(0, len(idx), 3)]
            ply.write_text("\n".join(lines) + "\n")
            mat = doc["materials"][prim["material"]]
            pbr = mat["pbrMetallicRoughness"]
            color = pbr["baseColorFactor"][:3]
            ext = mat.get("extensions", {})
            transmission = ext.get("KHR_materials_transmission", {}).get("transmissionFactor", 0.0)
            if pbr.get("metallicFactor", 1.0) == 1.0:
                bsdf = {"type": "conductor", "material": "none",
                        "specular_reflectance": {"type": "rgb", "value": color}}
            elif transmission == 1.0:
                bsdf = {"type": "dielectric", "int_ior": ext.get("KHR_materials_ior", {}).get("ior", 1.5),
                        "ext_ior": 1.0, "specular_transmittance": {"type": "rgb", "value": color}}
            elif pbr.get("metallicFactor", 1.0) == 0.0 and transmission == 0.0:
                bsdf = {"type": "twosided", "bsdf": {"type": "diffuse",
                                                    "reflectance": {"type": "rgb", "value": color}}}
            else:
                raise SystemExit(f"material {mat.get('name')}: lobe mixtures are not translated")
            shape = {"type": "ply", "filename": str(ply), "face_normals": nor is None, "bsdf": bsdf}
            emissive = mat.get("emissiveFactor", [0, 0, 0])
            strength = ext.get("KHR_materials_emissive_strength", {}).get("emissiveStrength", 1.0)
            if max(emissive) > 0:
                shape["emitter"] = {"type": "area", "radiance": {"type": "rgb",
                                                                 "value": [c * strength for c in emissive]}}
            scene[f"shape{n}_{p}"] = shape
    image = mi.render(mi.load_dict(scene))
    mi.util.write_bitmap(args.output, image)


if __name__ == "__main__":
    main()
