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
MIS), one-sided area emitters, and a perspective camera; and the textured
scene's textures (class Textures: base colour, metallic-roughness,
emissive and normal textures from embedded PNGs, KHR_texture_transform's
scale and offset, alpha MASK through Mitsuba's `mask` under `volpath`);
and KHR_lights_punctual point and directional lights as Mitsuba's `point`
and `directional` emitters (spots only left out, with --skip-spots).
Usage (from the repository root):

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
    python3 scripts/mitsuba_reference.py scenes/textured.gltf \
        tests/data/textured-mitsuba-64.exr --size 64 --spp 65536 --depth 8 \
        --variant llvm_ad_rgb
    python3 scripts/mitsuba_reference.py scenes/punctual-lights.gltf \
        tests/data/punctual-point-mitsuba-64.exr --size 64 --spp 65536 --depth 8 \
        --variant llvm_ad_rgb --skip-spots

The benchmark suite's references (tests/data/suite, which `pipecast bench`
measures against by default) were made with

    python3 scripts/mitsuba_reference.py --suite scenes/suite/suite.json \
        tests/data/suite --size 128 --spp 16384

which renders each scene the script translates at its light depth (the
command for each is written beside its image) and names the others with
the reason: scene 14 (punctual-lights.gltf), whose spot light's smooth
cone has no Mitsuba equivalent. The dense mesh of scene 9 is pipecast's
procedural torus knot, generated here by the same formulas. The held-out
set's (tests/data/heldout) with

    python3 scripts/mitsuba_reference.py --suite bench/heldout.json \
        tests/data/heldout --size 256 --spp 8192

The committed references were made with exactly these commands (the first
two with the scalar_rgb variant, which needs no LLVM; the `gltf` BSDF is
a Python plugin, which the llvm_ad_rgb variant runs vectorised: Dr.Jit
3.9 needs an LLVM newer than Debian 12's default 15, so these ran with
`apt-get install libllvm19` and
DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1). --size is
the image height; the width follows the camera's aspect ratio. The script
now renders in passes of 4096 spp (see main); the references before the
textured scene's were made in one pass, the same estimate with other
random numbers.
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
    comps = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc["type"]]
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
            self.roughness = props["roughness"]
            self.alpha = props["roughness"] ** 2
            self.specular = props["specular"]
            self.f0 = ((props["ior"] - 1.0) / (props["ior"] + 1.0)) ** 2
            # glTF's baseColorTexture (sRGB decoded) and metallicRoughnessTexture
            # (blue: metallic, green: roughness), scaling the factors.
            self.color_tex = props["base_color_tex"] if "base_color_tex" in props else None
            self.mr_tex = props["mr_tex"] if "mr_tex" in props else None
            self.smooth_layer = self.alpha == 0.0 and self.mr_tex is None
            flags = mi.BSDFFlags.FrontSide
            flags |= mi.BSDFFlags.DeltaReflection if self.smooth_layer else mi.BSDFFlags.GlossyReflection
            if self.metallic < 1.0 or self.mr_tex is not None:
                flags |= mi.BSDFFlags.DiffuseReflection
            self.m_components = [flags]
            self.m_flags = flags

        def params(self, si, active=True):
            """The base colour, metallic and GGX alpha at `si`: the factors
            times the textures (alpha as pipecast: roughness^2, at least 1e-4
            where the roughness is not 0)."""
            c = self.color if self.color_tex is None else self.color * self.color_tex.eval(si, active)
            metallic, alpha = mi.Float(self.metallic), mi.Float(self.alpha)
            if self.mr_tex is not None:
                mr = self.mr_tex.eval(si, active)
                metallic = self.metallic * mr.z
                r = self.roughness * mr.y
                alpha = dr.select(r > 0.0, dr.maximum(r * r, 1e-4), 0.0)
            return c, metallic, alpha

        def d(self, h, alpha):
            a2 = alpha * alpha
            t = h.z * h.z * (a2 - 1.0) + 1.0
            return a2 / (dr.pi * t * t)

        def v(self, nl, nv, alpha):
            a2 = alpha * alpha
            return 0.5 / (nl * dr.sqrt(nv * nv * (1.0 - a2) + a2) + nv * dr.sqrt(nl * nl * (1.0 - a2) + a2))

        def delta_share(self, wi, metallic):
            """The probability of the smooth layer's delta reflection."""
            return (1.0 - metallic) * self.specular * schlick(self.f0, mi.Frame3f.cos_theta(wi))

        def value(self, wi, wo, p):
            """f cos_o, the delta layer left out; p = params(si)."""
            c, metallic, alpha = p
            ci, co = mi.Frame3f.cos_theta(wi), mi.Frame3f.cos_theta(wo)
            h = dr.normalize(wi + wo)
            vh = dr.dot(wi, h)
            diffuse = (1.0 - metallic) * (1.0 - self.specular * schlick(self.f0, vh)) * c / dr.pi
            f = mi.Color3f(diffuse)
            if not self.smooth_layer:
                dv = self.d(h, alpha) * self.v(co, ci, alpha)
                metal = mi.Color3f(schlick(c.x, vh), schlick(c.y, vh), schlick(c.z, vh))
                f += (metallic * metal + (1.0 - metallic) * self.specular * schlick(self.f0, vh)) * dv
            return dr.select((ci > 0) & (co > 0), f * co, 0.0)

        def p_spec(self, metallic):
            """Share of samples for the GGX lobe (with a diffuse base)."""
            return dr.select(metallic == 1.0, 1.0, 0.5)

        def density(self, wi, wo, p):
            _, metallic, alpha = p
            ci, co = mi.Frame3f.cos_theta(wi), mi.Frame3f.cos_theta(wo)
            if self.smooth_layer:
                pd = (1.0 - self.delta_share(wi, metallic)) * co / dr.pi
            else:
                h = dr.normalize(wi + wo)
                spec = self.d(h, alpha) * h.z / (4.0 * dr.abs(dr.dot(wi, h)))
                ps = self.p_spec(metallic)
                pd = ps * spec + (1.0 - ps) * co / dr.pi
            return dr.select((ci > 0) & (co > 0), pd, 0.0)

        def sample(self, ctx, si, sample1, sample2, active):
            wi = si.wi
            p = self.params(si, active)
            _, metallic, alpha = p
            bs = mi.BSDFSample3f()
            cos_dir = mi.warp.square_to_cosine_hemisphere(sample2)
            if self.smooth_layer:
                pd = self.delta_share(wi, metallic)
                delta = sample1 < pd
                wo = dr.select(delta, mi.Vector3f(-wi.x, -wi.y, wi.z), cos_dir)
                bs.wo = wo
                bs.pdf = dr.select(delta, pd, self.density(wi, wo, p))
                bs.sampled_type = dr.select(delta, mi.UInt32(+mi.BSDFFlags.DeltaReflection),
                                            mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
                weight = dr.select(delta, mi.Color3f(1.0), self.value(wi, wo, p) / bs.pdf)
            else:
                spec = sample1 < self.p_spec(metallic)
                # A GGX normal with density D(h) cos(theta_h).
                a2 = alpha * alpha
                c2 = (1.0 - sample2.x) / (1.0 + (a2 - 1.0) * sample2.x)
                sin_t = dr.sqrt(clamp01(1.0 - c2))
                phi = 2.0 * dr.pi * sample2.y
                h = mi.Vector3f(sin_t * dr.cos(phi), sin_t * dr.sin(phi), dr.sqrt(c2))
                refl = 2.0 * dr.dot(wi, h) * h - wi
                wo = dr.select(spec, refl, cos_dir)
                bs.wo = wo
                bs.pdf = self.density(wi, wo, p)
                bs.sampled_type = dr.select(spec, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                            mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
                weight = self.value(wi, wo, p) / bs.pdf
            bs.eta = 1.0
            bs.sampled_component = 0
            ok = active & (mi.Frame3f.cos_theta(wi) > 0) & (mi.Frame3f.cos_theta(bs.wo) > 0) & (bs.pdf > 0)
            return (bs, dr.select(ok, weight, 0.0))

        def eval(self, ctx, si, wo, active):
            return self.value(si.wi, wo, self.params(si, active))

        def pdf(self, ctx, si, wo, active):
            return self.density(si.wi, wo, self.params(si, active))

        def eval_pdf(self, ctx, si, wo, active):
            p = self.params(si, active)
            return self.value(si.wi, wo, p), self.density(si.wi, wo, p)

        def to_string(self):
            return "GltfBsdf[]"

    mi.register_bsdf("gltf", lambda props: GltfBsdf(props))


def srgb_decode(c):
    import numpy as np
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


class Textures:
    """glTF textures as Mitsuba `bitmap` textures: embedded PNGs decoded to
    float arrays here (sRGB decoded for colour, raw for data), the sampler's
    magnification filter (nearest or bilinear; repeat wrapping, the only
    mode the bundled scenes use) and KHR_texture_transform's scale and
    offset as the bitmap's `to_uv`. pipecast's and Mitsuba's texture
    coordinates agree as written in the PLY files (v down the image)."""

    def __init__(self, doc, tmp):
        self.doc, self.tmp = doc, tmp

    def texels(self, info):
        """The texture's RGBA texels as floats in [0, 1], rows top to bottom."""
        import numpy as np
        image = self.doc["images"][self.doc["textures"][info["index"]]["source"]]
        path = self.tmp / f"image{info['index']}.png"
        path.write_bytes(base64.b64decode(image["uri"].split(",", 1)[1]))
        # The 8-bit values as stored (a conversion would decode sRGB for
        # the data textures too).
        raw = np.array(mi.Bitmap(str(path)))
        if raw.dtype != np.uint8:
            raise SystemExit(f"image {path.name}: only 8-bit PNGs are translated")
        raw = raw.astype(np.float64) / 255.0
        if raw.shape[2] == 3:
            raw = np.concatenate([raw, np.ones_like(raw[:, :, :1])], axis=2)
        return raw

    def bitmap(self, info, array):
        """A bitmap texture of `array` (linear values) as `info` samples it."""
        tex = self.doc["textures"][info["index"]]
        sampler = self.doc.get("samplers", [{}])[tex["sampler"]] if "sampler" in tex else {}
        transform = info.get("extensions", {}).get("KHR_texture_transform", {})
        if transform.get("rotation", 0.0) != 0.0 or "texCoord" in transform or info.get("texCoord", 0) != 0:
            raise SystemExit("texture transforms with rotation, and TEXCOORD_1, are not translated")
        scale = transform.get("scale", [1.0, 1.0])
        offset = transform.get("offset", [0.0, 0.0])
        to_uv = mi.ScalarTransform3f().translate(offset) @ mi.ScalarTransform3f().scale(scale)
        return {"type": "bitmap", "bitmap": mi.Bitmap(array.astype("float32")), "raw": True,
                "filter_type": "nearest" if sampler.get("magFilter") == 9728 else "bilinear",
                "wrap_mode": "repeat", "to_uv": to_uv}

    def colour(self, info, factor=(1.0, 1.0, 1.0)):
        """An sRGB colour texture times `factor`, linear."""
        import numpy as np
        t = self.texels(info)
        return self.bitmap(info, srgb_decode(t[:, :, :3]) * np.array(factor))

    def data(self, info):
        return self.bitmap(info, self.texels(info)[:, :, :3])

    def alpha(self, info):
        return self.bitmap(info, self.texels(info)[:, :, 3:4])


def torus_knot(center, radius, triangles, ply):
    """Writes pipecast's procedural torus knot (src/scene/procedural.rs,
    the same formulas) as a PLY of shared grid vertices with its smooth
    normals: the suite's dense mesh, which its glTF file only names."""
    import numpy as np
    sides = 200
    rings = max(triangles // (2 * sides), 3)

    def curve(t):
        r = 2.0 + np.cos(3.0 * t)
        return np.stack([r * np.cos(2.0 * t), np.sin(3.0 * t), r * np.sin(2.0 * t)], axis=-1)

    i, j = np.meshgrid(np.arange(rings), np.arange(sides), indexing="ij")
    t = 2.0 * math.pi * i / rings
    a = 2.0 * math.pi * j / sides
    c = curve(t)
    tangent = curve(t + 1e-4) - curve(t - 1e-4)
    tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
    core = np.stack([np.cos(2.0 * t), np.zeros_like(t), np.sin(2.0 * t)], axis=-1) * 2.0
    n1 = np.cross(tangent, c - core)
    n1 /= np.linalg.norm(n1, axis=-1, keepdims=True)
    n2 = np.cross(tangent, n1)
    bump = (1.0 + 0.12 * np.sin(60.0 * t) * np.sin(9.0 * a))[..., None]
    tube = (n1 * np.cos(a)[..., None] + n2 * np.sin(a)[..., None]) * 0.32 * bump
    grid = np.asarray(center) + (c + tube) * (radius / 3.4)
    # Each grid point's normal: the cross product of its central differences.
    du = np.roll(grid, -1, axis=0) - np.roll(grid, 1, axis=0)
    dv = np.roll(grid, -1, axis=1) - np.roll(grid, 1, axis=1)
    normal = np.cross(du, dv)
    length = np.linalg.norm(normal, axis=-1, keepdims=True)
    normal = np.where(length > 0, normal / np.where(length > 0, length, 1.0), 0.0)
    at = lambda i, j: (i % rings) * sides + j % sides
    faces = []
    for i in range(rings):
        for j in range(sides):
            q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]
            faces += [(q[0], q[1], q[2]), (q[0], q[2], q[3])]
    with open(ply, "w") as f:
        f.write("ply\nformat ascii 1.0\nelement vertex %d\n" % (rings * sides))
        f.write("".join(f"property float {k}\n" for k in ["x", "y", "z", "nx", "ny", "nz"]))
        f.write("element face %d\nproperty list uchar int vertex_indices\nend_header\n" % len(faces))
        for p, n in zip(grid.reshape(-1, 3), normal.reshape(-1, 3)):
            f.write("%.9g %.9g %.9g %.9g %.9g %.9g\n" % (*p, *n))
        f.write("".join("3 %d %d %d\n" % face for face in faces))


def shape_for(doc, mat, ply, nor, textures, scene):
    """A Mitsuba shape of the PLY mesh `ply` with glTF material `mat`
    translated (`nor`: whether the mesh has vertex normals)."""
    pbr = mat["pbrMetallicRoughness"]
    color = pbr["baseColorFactor"][:3]
    ext = mat.get("extensions", {})
    transmission = ext.get("KHR_materials_transmission", {}).get("transmissionFactor", 0.0)
    metallic = pbr.get("metallicFactor", 1.0)
    roughness = pbr.get("roughnessFactor", 1.0)
    specular = ext.get("KHR_materials_specular", {}).get("specularFactor", 1.0)
    ior = ext.get("KHR_materials_ior", {}).get("ior", 1.5)
    textured = "baseColorTexture" in pbr or "metallicRoughnessTexture" in pbr
    if textured and not (transmission == 0.0 and (roughness > 0.0 or specular == 0.0)):
        raise SystemExit(f"material {mat.get('name')}: textures are translated on rough or Lambertian materials")
    if textured and specular == 0.0 and metallic == 0.0 and "metallicRoughnessTexture" not in pbr:
        bsdf = {"type": "twosided", "bsdf": {
            "type": "diffuse", "reflectance": textures.colour(pbr["baseColorTexture"], color)}}
    elif textured:
        plugin = {"type": "gltf", "r": color[0], "g": color[1], "b": color[2], "metallic": float(metallic),
                  "roughness": float(roughness), "specular": float(specular), "ior": float(ior)}
        if "baseColorTexture" in pbr:
            plugin["base_color_tex"] = textures.colour(pbr["baseColorTexture"])
        if "metallicRoughnessTexture" in pbr:
            plugin["mr_tex"] = textures.data(pbr["metallicRoughnessTexture"])
        bsdf = {"type": "twosided", "bsdf": plugin}
    elif metallic == 1.0 and roughness == 0.0:
        # Opaque surfaces reflect from both sides in pipecast (a mirror
        # whose normal faces away, as suite scene 1's does, still shows).
        bsdf = {"type": "twosided", "bsdf": {"type": "conductor", "material": "none",
                                             "specular_reflectance": {"type": "rgb", "value": color}}}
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
    if "normalTexture" in mat:
        # Mitsuba's frame: x along dp/du, y along n x dp/du: glTF's
        # MikkTSpace frame where the bitangent sign is +1 (the
        # bundled scenes' maps).
        if mat["normalTexture"].get("scale", 1.0) != 1.0:
            raise SystemExit(f"material {mat.get('name')}: a normal map scale is not translated")
        # Mitsuba's own artefact controls (since 3.7.1: flipping a
        # bent normal that faces away, and a terminator-shadowing
        # term) are off: the plain model, as pipecast renders it.
        bsdf["bsdf"] = {"type": "normalmap", "normalmap": textures.data(mat["normalTexture"]),
                        "flip_invalid_normals": False, "use_shadowing_function": False,
                        "bsdf": bsdf["bsdf"]}
    if mat.get("alphaMode") == "MASK":
        # A cut-out: glTF's alpha test, for 0/1 alpha texels exactly
        # Mitsuba's opacity (volpath passes shadow rays through it).
        if "baseColorTexture" not in pbr:
            raise SystemExit(f"material {mat.get('name')}: MASK without a texture is not translated")
        bsdf = {"type": "mask", "opacity": textures.alpha(pbr["baseColorTexture"]), "bsdf": bsdf}
        scene["integrator"]["type"] = "volpath"
    shape = {"type": "ply", "filename": str(ply), "face_normals": nor is None, "bsdf": bsdf}
    emissive = mat.get("emissiveFactor", [0, 0, 0])
    strength = ext.get("KHR_materials_emissive_strength", {}).get("emissiveStrength", 1.0)
    if max(emissive) > 0 and "emissiveTexture" in mat:
        shape["emitter"] = {"type": "area", "radiance": textures.colour(
            mat["emissiveTexture"], [c * strength for c in emissive])}
    elif max(emissive) > 0:
        shape["emitter"] = {"type": "area", "radiance": {"type": "rgb",
                                                         "value": [c * strength for c in emissive]}}
    return shape


def suite(argv):
    """`--suite MANIFEST OUT [--size N] [--spp N]`: every scene of a suite
    manifest that this script translates, as OUT/NN-NAME-NxN.exr with the
    command that made it beside it (.txt); the scenes it cannot translate
    are listed with the reason."""
    import subprocess
    import sys
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", required=True)
    ap.add_argument("out")
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--spp", type=int, default=16384)
    ap.add_argument("--only", type=int, nargs="*", help="scene numbers (default: all)")
    args = ap.parse_args(argv)
    manifest = Path(args.suite)
    entries = json.loads(manifest.read_text())["scenes"]
    Path(args.out).mkdir(parents=True, exist_ok=True)
    for number, entry in enumerate(entries, 1):
        if args.only and number not in args.only:
            continue
        scene = Path(__import__("os").path.normpath(manifest.parent / entry["file"]))
        stem = scene.stem if scene.stem.startswith(f"{number:02}-") else f"{number:02}-{scene.stem}"
        out = Path(args.out) / f"{stem}-{args.size}x{args.size}.exr"
        command = ["python3", "scripts/mitsuba_reference.py", str(scene), str(out), "--size", str(args.size),
                   "--width", str(args.size), "--spp", str(args.spp), "--depth", str(entry["depth"]),
                   "--variant", "llvm_ad_rgb"]
        if entry.get("env"):
            env = __import__("os").path.normpath(manifest.parent / entry["env"])
            command += ["--env", env, "--env-rotate", str(entry.get("env_rotate", 0.0))]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            reason = (done.stderr.strip().splitlines() or ["?"])[-1]
            print(f"scene {number} ({scene.name}): not translated: {reason}", file=sys.stderr)
            continue
        out.with_suffix(".txt").write_text(" ".join(command) + "\n")
        print(f"scene {number}: {out}", file=sys.stderr)


def main():
    import sys
    if "--suite" in sys.argv:
        return suite(sys.argv[1:])
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("output")
    ap.add_argument("--size", type=int, default=64, help="the image height")
    ap.add_argument("--width", type=int, help="the image width (default: from the height and the camera's aspect)")
    ap.add_argument("--spp", type=int, default=16384)
    ap.add_argument("--depth", type=int, default=8)
    ap.add_argument("--variant", default="scalar_rgb")
    ap.add_argument("--env", help="an equirectangular environment, as pipecast's --env")
    ap.add_argument("--env-rotate", type=float, default=0.0, help="degrees about +y, as pipecast's --env-rotate")
    ap.add_argument("--env-strength", type=float, default=1.0)
    ap.add_argument("--skip-spots", action="store_true",
                    help="leave KHR_lights_punctual spot lights out (their falloff has no Mitsuba equivalent)")
    args = ap.parse_args()
    mi.set_variant(args.variant)
    register_gltf()

    doc = json.loads(Path(args.scene).read_text())
    uri = doc["buffers"][0]["uri"]
    blob = base64.b64decode(uri.split(",", 1)[1])
    scene = {"type": "scene", "integrator": {"type": "path", "max_depth": args.depth}}
    tmp = Path(tempfile.mkdtemp())
    textures = Textures(doc, tmp)
    root = doc["scenes"][doc.get("scene", 0)]
    if any("children" in node for node in doc["nodes"]) or len(root["nodes"]) != len(doc["nodes"]):
        raise SystemExit("node hierarchies are not supported by this script: every node must be a root")
    for k, m in enumerate(root.get("extras", {}).get("pipecast_procedural", [])):
        if m["mesh"] != "torus-knot":
            raise SystemExit(f"procedural mesh {m['mesh']} is not translated")
        ply = tmp / f"procedural{k}.ply"
        torus_knot(m["center"], m["radius"], m["triangles"], ply)
        if "material" not in m:
            raise SystemExit("a procedural mesh without a material is not translated")
        mat = doc["materials"][m["material"]]
        scene[f"procedural{k}"] = shape_for(doc, mat, ply, True, textures, scene)
    for n, node in enumerate(doc["nodes"]):
        offset, rot, scale = node_transform(node)
        if "camera" in node:
            cam = doc["cameras"][node["camera"]]["perspective"]
            width = args.width or round(args.size * cam.get("aspectRatio", 1.0))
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
        light = node.get("extensions", {}).get("KHR_lights_punctual")
        if light is not None:
            spec = doc["extensions"]["KHR_lights_punctual"]["lights"][light["light"]]
            value = [c * spec.get("intensity", 1.0) for c in spec.get("color", [1.0, 1.0, 1.0])]
            if spec["type"] == "point":
                # Radiant intensity, irradiance I cos / r^2: pipecast's units.
                scene[f"light{n}"] = {"type": "point", "position": offset,
                                      "intensity": {"type": "rgb", "value": value}}
            elif spec["type"] == "directional":
                scene[f"light{n}"] = {"type": "directional", "direction": apply(rot, [0.0, 0.0, -1.0]),
                                      "irradiance": {"type": "rgb", "value": value}}
            elif not args.skip_spots:
                raise SystemExit("spot lights are not translated (Mitsuba's cone falloff is not glTF's): "
                                 "--skip-spots leaves them out")
        if "mesh" not in node:
            continue
        for p, prim in enumerate(doc["meshes"][node["mesh"]]["primitives"]):
            pos = accessor(doc, blob, prim["attributes"]["POSITION"])
            nor = accessor(doc, blob, prim["attributes"]["NORMAL"]) if "NORMAL" in prim["attributes"] else None
            idx = accessor(doc, blob, prim["indices"])
            uv = accessor(doc, blob, prim["attributes"]["TEXCOORD_0"]) if "TEXCOORD_0" in prim["attributes"] else None
            ply = tmp / f"mesh{n}_{p}.ply"
            props = ["property float x", "property float y", "property float z"]
            if nor:
                props += ["property float nx", "property float ny", "property float nz"]
            if uv:
                props += ["property float u", "property float v"]
            lines = ["ply", "format ascii 1.0", f"element vertex {len(pos)}", *props,
                     f"element face {len(idx) // 3}", "property list uchar int vertex_indices", "end_header"]
            for i, p_ in enumerate(pos):
                q = apply(rot, p_)
                v = " ".join(str(scale * q[k] + offset[k]) for k in range(3))
                lines.append(v + (" {} {} {}".format(*apply(rot, nor[i])) if nor else "")
                             + (" {} {}".format(*uv[i]) if uv else ""))
            lines += [f"3 {idx[i]} {idx[i + 1]} {idx[i + 2]}" for i in range(0, len(idx), 3)]
            ply.write_text("\n".join(lines) + "\n")
            mat = doc["materials"][prim["material"]]
            scene[f"shape{n}_{p}"] = shape_for(doc, mat, ply, nor, textures, scene)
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
    # In passes of at most 4096 samples per pixel with seeds 0, 1, ...,
    # averaged: one LLVM wavefront of all the samples of a 64-pixel-high
    # image at 65,536 spp (268 million lanes) ran for over ten minutes
    # where sixteen passes of 4096 take four.
    loaded = mi.load_dict(scene)
    passes = max(1, (args.spp + 4095) // 4096)
    if args.spp % passes:
        raise SystemExit(f"--spp {args.spp} must split into {passes} equal passes")
    image = None
    for seed in range(passes):
        part = mi.render(loaded, seed=seed, spp=args.spp // passes)
        image = part if image is None else image + part
    mi.util.write_bitmap(args.output, image / passes)


if __name__ == "__main__":
    main()
