#!/usr/bin/env python3
"""Renders a pipecast glTF scene with Mitsuba 3, an independent renderer, to
make the reference image that tests/reference.rs compares against.

Only what pipecast's bundled scenes use is translated, with pipecast's
material mapping: triangle meshes (with their vertex normals) under node
transforms (translation, rotation, scale), materials that are Lambertian
(two-sided; no specular layer), perfect mirrors (metallicFactor 1,
roughness 0), smooth glass (KHR_materials_transmission 1,
KHR_materials_ior), or glTF's metallic-roughness BRDF otherwise (rough
metals, dielectrics with their specular layer: the `gltf` BSDF below, the
specification's formulas written afresh in Dr.Jit, sampled by its own
strategy, GGX normals by D cos and cosine-weighted directions, one-sample
MIS), one-sided area emitters, and a perspective camera. Usage (from the
repository root):

    pip install mitsuba==3.9.1
    python3 scripts/mitsuba_reference.py scenes/cornell-box.gltf \
        tests/data/cornell-box-mitsuba-64.exr --size 64 --spp 32768 --depth 8
    python3 scripts/mitsuba_reference.py scenes/mirror-glass.gltf \
        tests/data/mirror-glass-mitsuba-64.exr --size 64 --spp 65536 --depth 8
    python3 scripts/mitsuba_reference.py scenes/material-grid.gltf \
        tests/data/material-grid-mitsuba-64.exr --size 64 --spp 65536 --depth 8 \
        --variant llvm_ad_rgb
    python3 scripts/mitsuba_reference.py scenes/material-grid.gltf \
        tests/data/material-grid-sky-mitsuba-64.exr --size 64 --spp 65536 --depth 8 \
        --variant llvm_ad_rgb --env scenes/sky.hdr --env-rotate 30

The committed references were made with exactly these commands (the first
two with the scalar_rgb variant, which needs no LLVM; the `gltf` BSDF is
a Python plugin, which the llvm_ad_rgb variant runs vectorised: Dr.Jit
3.9 needs an LLVM newer than Debian 12's default 15, so these ran with
`apt-get install libllvm19` and
DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1). --size is
the image height; the width follows the camera's aspect ratio.
"""
import argparse
import base64
import json
import math
import struct
import tempfile
from pathlib import Path

import drjit as dr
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


def node_transform(node):
    """The node's (translation, rotation matrix, uniform scale)."""
    if "matrix" in node:
        raise SystemExit("matrix nodes are not supported by this script")
    x, y, z, w = node.get("rotation", [0.0, 0.0, 0.0, 1.0])
    rot = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
           [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
           [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    scale = node.get("scale", [1.0, 1.0, 1.0])
    if len(set(scale)) != 1:
        raise SystemExit("non-uniform scales are not supported by this script")
    return node.get("translation", [0.0, 0.0, 0.0]), rot, scale[0]


def apply(rot, v):
    return [sum(rot[i][k] * v[k] for k in range(3)) for i in range(3)]


def clamp01(x):
    # Selects, not dr.clip: LLVM 15 (this machine's) cannot lower the
    # minimum/maximum intrinsics Dr.Jit emits for it.
    return dr.select(x < 0.0, 0.0, dr.select(x > 1.0, 1.0, x))


def schlick(f0, c):
    m = 1.0 - clamp01(c)
    m2 = m * m
    return f0 + (1.0 - f0) * (m2 * m2 * m)


def register_gltf():
    """Registers the `gltf` BSDF (Mitsuba's base classes exist only once a
    variant is set)."""

    class GltfBsdf(mi.BSDF):
        """glTF 2.0's metallic-roughness BRDF (Appendix B; KHR_materials_ior and
        KHR_materials_specular's factor): mix(dielectric, metal, metallic), the
        metal F(v.h) D V with F = Schlick from the base colour, the dielectric
        (1 - s F0(v.h)) c / pi + s F0(v.h) D V with F0 = ((ior - 1) / (ior + 1))^2,
        D = GGX, V = height-correlated Smith, alpha = roughness^2. At roughness 0
        the dielectric's layer is a delta reflection of weight s F(n.v)."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.color = mi.Color3f(props["r"], props["g"], props["b"])
            self.metallic = props["metallic"]
            self.alpha = props["roughness"] ** 2
            self.specular = props["specular"]
            self.f0 = ((props["ior"] - 1.0) / (props["ior"] + 1.0)) ** 2
            # Share of samples for the GGX lobe (with a diffuse base).
            self.p_spec = 1.0 if self.metallic == 1.0 else 0.5
            self.smooth_layer = self.alpha == 0.0
            flags = mi.BSDFFlags.FrontSide
            flags |= mi.BSDFFlags.DeltaReflection if self.smooth_layer else mi.BSDFFlags.GlossyReflection
            if self.metallic < 1.0:
                flags |= mi.BSDFFlags.DiffuseReflection
            self.m_components = [flags]
            self.m_flags = flags

        def d(self, h):
            a2 = self.alpha * self.alpha
            t = h.z * h.z * (a2 - 1.0) + 1.0
            return a2 / (dr.pi * t * t)

        def v(self, nl, nv):
            a2 = self.alpha * self.alpha
            return 0.5 / (nl * dr.sqrt(nv * nv * (1.0 - a2) + a2) + nv * dr.sqrt(nl * nl * (1.0 - a2) + a2))

        def delta_share(self, wi):
            """The probability of the smooth layer's delta reflection."""
            return (1.0 - self.metallic) * self.specular * schlick(self.f0, mi.Frame3f.cos_theta(wi))

        def value(self, wi, wo):
            """f cos_o, the delta layer left out."""
            ci, co = mi.Frame3f.cos_theta(wi), mi.Frame3f.cos_theta(wo)
            h = dr.normalize(wi + wo)
            vh = dr.dot(wi, h)
            diffuse = (1.0 - self.metallic) * (1.0 - self.specular * schlick(self.f0, vh)) * self.color / dr.pi
            f = mi.Color3f(diffuse)
            if not self.smooth_layer:
                dv = self.d(h) * self.v(co, ci)
                metal = mi.Color3f(schlick(self.color.x, vh), schlick(self.color.y, vh), schlick(self.color.z, vh))
                f += (self.metallic * metal + (1.0 - self.metallic) * self.specular * schlick(self.f0, vh)) * dv
            return dr.select((ci > 0) & (co > 0), f * co, 0.0)

        def density(self, wi, wo):
            ci, co = mi.Frame3f.cos_theta(wi), mi.Frame3f.cos_theta(wo)
            if self.smooth_layer:
                p = (1.0 - self.delta_share(wi)) * co / dr.pi
            else:
                h = dr.normalize(wi + wo)
                spec = self.d(h) * h.z / (4.0 * dr.abs(dr.dot(wi, h)))
                p = self.p_spec * spec + (1.0 - self.p_spec) * co / dr.pi
            return dr.select((ci > 0) & (co > 0), p, 0.0)

        def sample(self, ctx, si, sample1, sample2, active):
            wi = si.wi
            bs = mi.BSDFSample3f()
            cos_dir = mi.warp.square_to_cosine_hemisphere(sample2)
            if self.smooth_layer:
                pd = self.delta_share(wi)
                delta = sample1 < pd
                wo = dr.select(delta, mi.Vector3f(-wi.x, -wi.y, wi.z), cos_dir)
                bs.wo = wo
                bs.pdf = dr.select(delta, pd, self.density(wi, wo))
                bs.sampled_type = dr.select(delta, mi.UInt32(+mi.BSDFFlags.DeltaReflection),
                                            mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
                weight = dr.select(delta, mi.Color3f(1.0), self.value(wi, wo) / bs.pdf)
            else:
                spec = sample1 < self.p_spec
                # A GGX normal with density D(h) cos(theta_h).
                a2 = self.alpha * self.alpha
                c2 = (1.0 - sample2.x) / (1.0 + (a2 - 1.0) * sample2.x)
                sin_t = dr.sqrt(clamp01(1.0 - c2))
                phi = 2.0 * dr.pi * sample2.y
                h = mi.Vector3f(sin_t * dr.cos(phi), sin_t * dr.sin(phi), dr.sqrt(c2))
                refl = 2.0 * dr.dot(wi, h) * h - wi
                wo = dr.select(spec, refl, cos_dir)
                bs.wo = wo
                bs.pdf = self.density(wi, wo)
                bs.sampled_type = dr.select(spec, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                            mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
                weight = self.value(wi, wo) / bs.pdf
            bs.eta = 1.0
            bs.sampled_component = 0
            ok = active & (mi.Frame3f.cos_theta(wi) > 0) & (mi.Frame3f.cos_theta(bs.wo) > 0) & (bs.pdf > 0)
            return (bs, dr.select(ok, weight, 0.0))

        def eval(self, ctx, si, wo, active):
            return self.value(si.wi, wo)

        def pdf(self, ctx, si, wo, active):
            return self.density(si.wi, wo)

        def eval_pdf(self, ctx, si, wo, active):
            return self.value(si.wi, wo), self.density(si.wi, wo)

        def to_string(self):
            return "GltfBsdf[]"

    mi.register_bsdf("gltf", lambda props: GltfBsdf(props))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("output")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--spp", type=int, default=16384)
    ap.add_argument("--depth", type=int, default=8)
    ap.add_argument("--variant", default="scalar_rgb")
    ap.add_argument("--env", help="an equirectangular environment, as pipecast's --env")
    ap.add_argument("--env-rotate", type=float, default=0.0, help="degrees about +y, as pipecast's --env-rotate")
    ap.add_argument("--env-strength", type=float, default=1.0)
    args = ap.parse_args()
    mi.set_variant(args.variant)
    register_gltf()

    doc = json.loads(Path(args.scene).read_text())
    uri = doc["buffers"][0]["uri"]
    blob = base64.b64decode(uri.split(",", 1)[1])
    scene = {"type": "scene", "integrator": {"type": "path", "max_depth": args.depth}}
    tmp = Path(tempfile.mkdtemp())
    for n, node in enumerate(doc["nodes"]):
        offset, rot, scale = node_transform(node)
        if "camera" in node:
            cam = doc["cameras"][node["camera"]]["perspective"]
            width = round(args.size * cam.get("aspectRatio", 1.0))
            forward = apply(rot, [0.0, 0.0, -1.0])
            scene["sensor"] = {
                "type": "perspective",
                "fov_axis": "y",
                "fov": math.degrees(cam["yfov"]),
                "to_world": mi.ScalarTransform4f().look_at(
                    origin=offset, target=[offset[k] + forward[k] for k in range(3)], up=apply(rot, [0, 1, 0])),
                "film": {"type": "hdrfilm", "width": width, "height": args.size,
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
            for i, p_ in enumerate(pos):
                q = apply(rot, p_)
                v = " ".join(str(scale * q[k] + offset[k]) for k in range(3))
                lines.append(v + (" {} {} {}".format(*apply(rot, nor[i])) if nor else ""))
            lines += [f"3 {idx[i]} {idx[i + 1]} {idx[i + 2]}" for i in range(0, len(idx), 3)]
            ply.write_text("\n".join(lines) + "\n")
            mat = doc["materials"][prim["material"]]
            pbr = mat["pbrMetallicRoughness"]
            color = pbr["baseColorFactor"][:3]
            ext = mat.get("extensions", {})
            transmission = ext.get("KHR_materials_transmission", {}).get("transmissionFactor", 0.0)
            metallic = pbr.get("metallicFactor", 1.0)
            roughness = pbr.get("roughnessFactor", 1.0)
            specular = ext.get("KHR_materials_specular", {}).get("specularFactor", 1.0)
            ior = ext.get("KHR_materials_ior", {}).get("ior", 1.5)
            if metallic == 1.0 and roughness == 0.0:
                bsdf = {"type": "conductor", "material": "none",
                        "specular_reflectance": {"type": "rgb", "value": color}}
            elif transmission == 1.0 and roughness == 0.0:
                bsdf = {"type": "dielectric", "int_ior": ior,
                        "ext_ior": 1.0, "specular_transmittance": {"type": "rgb", "value": color}}
            elif metallic == 0.0 and transmission == 0.0 and specular == 0.0:
                bsdf = {"type": "twosided", "bsdf": {"type": "diffuse",
                                                    "reflectance": {"type": "rgb", "value": color}}}
            elif transmission == 0.0:
                bsdf = {"type": "twosided", "bsdf": {
                    "type": "gltf", "r": color[0], "g": color[1], "b": color[2], "metallic": float(metallic),
                    "roughness": float(roughness), "specular": float(specular), "ior": float(ior)}}
            else:
                raise SystemExit(f"material {mat.get('name')}: lobe mixtures are not translated")
            shape = {"type": "ply", "filename": str(ply), "face_normals": nor is None, "bsdf": bsdf}
            emissive = mat.get("emissiveFactor", [0, 0, 0])
            strength = ext.get("KHR_materials_emissive_strength", {}).get("emissiveStrength", 1.0)
            if max(emissive) > 0:
                shape["emitter"] = {"type": "area", "radiance": {"type": "rgb",
                                                                 "value": [c * strength for c in emissive]}}
            scene[f"shape{n}_{p}"] = shape
    if args.env:
        # Mitsuba's envmap has pipecast's mapping but interpolates bilinearly
        # where pipecast takes the nearest texel: each texel repeated 8 x 8
        # makes the two agree but within 1/16 texel of its edges.
        import numpy as np
        texels = np.array(mi.Bitmap(args.env).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32))
        texels = np.repeat(np.repeat(texels, 8, axis=0), 8, axis=1)
        scene["environment"] = {
            "type": "envmap", "bitmap": mi.Bitmap(texels), "scale": args.env_strength,
            "to_world": mi.ScalarTransform4f().rotate(axis=[0, 1, 0], angle=args.env_rotate),
        }
    image = mi.render(mi.load_dict(scene))
    mi.util.write_bitmap(args.output, image)


if __name__ == "__main__":
    main()
