#!/usr/bin/env python3
"""Writes pipecast's bundled glTF scenes into scenes/.

Each scene is one self-contained .gltf (its buffer embedded as a data URI),
so the default scene can live inside the binary. Run from the repository
root: python3 scripts/make_scenes.py
Also writes the benchmark suite, scenes/suite/01-*.gltf to 12-*.gltf, and
the held-out set, scenes/heldout/ (with bench/heldout.json).
(`--dense-sphere OUT.gltf [TRIANGLES]` writes the 2-million-triangle
measurement scene, or one of about TRIANGLES.)
"""
import base64
import json
import math
import struct
import zlib
from pathlib import Path

# Reflectances and emission of the classic Cornell box as Mitsuba 3's
# `cbox` scene gives them (linear RGB).
WHITE = [0.885809, 0.698859, 0.666422]
RED = [0.570068, 0.0430135, 0.0443706]
GREEN = [0.105421, 0.37798, 0.076425]
LIGHT = [18.387, 13.9873, 6.75357]


class Gltf:
    def __init__(self):
        self.blob = bytearray()
        self.doc = {
            "asset": {"version": "2.0", "generator": "pipecast scripts/make_scenes.py"},
            "scene": 0,
            "scenes": [{"nodes": []}],
            "nodes": [],
            "meshes": [],
            "materials": [],
            "accessors": [],
            "bufferViews": [],
            "buffers": [],
        }
        self.extensions = set()

    def _view(self, data, target):
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc["bufferViews"].append(
            {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data), "target": target}
        )
        self.blob += data
        return len(self.doc["bufferViews"]) - 1

    def material(self, name, color, emission=None, strength=1.0, metallic=0.0, transmission=0.0, ior=None,
                 roughness=None, layer=False):
        """Without `roughness`, a smooth metal or glass, or a Lambertian
        dielectric (no specular layer); `layer` keeps the dielectric's
        specular layer (glTF's default)."""
        if roughness is None:
            roughness = 0.0 if metallic > 0 or transmission > 0 else 1.0
        m = {
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorFactor": color + [1.0],
                "metallicFactor": metallic,
                "roughnessFactor": roughness,
            },
        }
        ext = {}
        if metallic == 0 and transmission == 0 and not layer:
            # Lambertian: the dielectric without its specular layer.
            ext["KHR_materials_specular"] = {"specularFactor": 0.0}
        if emission:
            m["emissiveFactor"] = emission
            if strength != 1.0:
                ext["KHR_materials_emissive_strength"] = {"emissiveStrength": strength}
        if transmission:
            ext["KHR_materials_transmission"] = {"transmissionFactor": transmission}
        if ior is not None:
            ext["KHR_materials_ior"] = {"ior": ior}
        if ext:
            m["extensions"] = ext
            self.extensions.update(ext)
        self.doc["materials"].append(m)
        return len(self.doc["materials"]) - 1

    def geometry(self, positions, normals, indices, uvs=None):
        """Accessors for a triangle list, to be shared by several meshes
        (with TEXCOORD_0 when `uvs` are given)."""
        pos = b"".join(struct.pack("<3f", *p) for p in positions)
        nor = b"".join(struct.pack("<3f", *n) for n in normals)
        idx = b"".join(struct.pack("<I", i) for i in indices)
        lo = [min(p[k] for p in positions) for k in range(3)]
        hi = [max(p[k] for p in positions) for k in range(3)]
        acc = self.doc["accessors"]
        acc.append({"bufferView": self._view(pos, 34962), "componentType": 5126, "count": len(positions),
                    "type": "VEC3", "min": lo, "max": hi})
        acc.append({"bufferView": self._view(nor, 34962), "componentType": 5126, "count": len(normals), "type": "VEC3"})
        acc.append({"bufferView": self._view(idx, 34963), "componentType": 5125, "count": len(indices), "type": "SCALAR"})
        n = len(acc)
        if uvs is None:
            return (n - 3, n - 2, n - 1, None)
        uv = b"".join(struct.pack("<2f", *t) for t in uvs)
        acc.append({"bufferView": self._view(uv, 34962), "componentType": 5126, "count": len(uvs), "type": "VEC2"})
        return (n - 3, n - 2, n - 1, n)

    def texture(self, name, width, height, texels, nearest=False):
        """An embedded RGB (or RGBA, by the texels' length) PNG texture
        (`texels` rows top to bottom, 0-255 tuples) with a repeating
        sampler; returns its texture index."""
        rows = b"".join(b"\x00" + bytes(c for px in texels[y * width:(y + 1) * width] for c in px)
                        for y in range(height))
        colour_type = 6 if len(texels[0]) == 4 else 2

        def chunk(kind, data):
            return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

        png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0))
               + chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b""))
        self.doc.setdefault("images", []).append(
            {"name": name, "uri": "data:image/png;base64," + base64.b64encode(png).decode()})
        sampler = {"wrapS": 10497, "wrapT": 10497}
        if nearest:
            sampler["magFilter"] = 9728
        self.doc.setdefault("samplers", []).append(sampler)
        self.doc.setdefault("textures", []).append(
            {"source": len(self.doc["images"]) - 1, "sampler": len(self.doc["samplers"]) - 1})
        return len(self.doc["textures"]) - 1

    def place(self, name, geometry, material, translation=(0, 0, 0), scale=1.0):
        """A node showing shared `geometry` with `material`, moved and scaled."""
        p, n, i, t = geometry
        attributes = {"POSITION": p, "NORMAL": n}
        if t is not None:
            attributes["TEXCOORD_0"] = t
        self.doc["meshes"].append({"name": name, "primitives": [
            {"attributes": attributes, "indices": i, "material": material}]})
        node = {"name": name, "mesh": len(self.doc["meshes"]) - 1}
        if any(translation):
            node["translation"] = list(translation)
        if scale != 1.0:
            node["scale"] = [scale] * 3
        self.doc["nodes"].append(node)
        self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)

    def mesh(self, name, positions, normals, indices, material):
        self.place(name, self.geometry(positions, normals, indices), material)

    def light(self, name, kind, color, intensity, translation, rotation=None, cone=None):
        """A KHR_lights_punctual light at a node of its own; `cone` is a
        spot's (inner, outer) half-angles in degrees."""
        light = {"name": name, "type": kind, "color": color, "intensity": intensity}
        if cone:
            light["spot"] = {"innerConeAngle": math.radians(cone[0]), "outerConeAngle": math.radians(cone[1])}
        lights = self.doc.setdefault("extensions", {}).setdefault("KHR_lights_punctual", {"lights": []})["lights"]
        lights.append(light)
        self.extensions.add("KHR_lights_punctual")
        node = {"name": name, "translation": list(translation),
                "extensions": {"KHR_lights_punctual": {"light": len(lights) - 1}}}
        if rotation:
            node["rotation"] = rotation
        self.doc["nodes"].append(node)
        self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)

    def camera(self, position, yfov_deg, aspect=1.0, pitch_deg=0.0):
        """A camera looking down -z, turned down by pitch_deg about x."""
        self.doc["cameras"] = [{"type": "perspective", "perspective": {
            "yfov": math.radians(yfov_deg), "aspectRatio": aspect, "znear": 0.01}}]
        node = {"name": "camera", "camera": 0, "translation": position}
        if pitch_deg:
            half = math.radians(-pitch_deg) / 2
            node["rotation"] = [math.sin(half), 0.0, 0.0, math.cos(half)]
        for i, n in enumerate(self.doc["nodes"]):
            if n.get("camera") == 0:  # a second call moves the camera
                self.doc["nodes"][i] = node
                return
        self.doc["nodes"].append(node)
        self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)

    def write(self, path):
        self.doc["buffers"] = [{"byteLength": len(self.blob),
                                "uri": "data:application/octet-stream;base64," + base64.b64encode(self.blob).decode()}]
        if self.extensions:
            self.doc["extensionsUsed"] = sorted(self.extensions)
        Path(path).write_text(json.dumps(self.doc, indent=1) + "\n")


def quad(a, b, c, d):
    """Two triangles a-b-c, a-c-d, counter-clockwise seen from the front."""
    e1 = [b[k] - a[k] for k in range(3)]
    e2 = [c[k] - a[k] for k in range(3)]
    n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]]
    length = math.sqrt(sum(x * x for x in n))
    n = [x / length for x in n]
    return [a, b, c, d], [n] * 4, [0, 1, 2, 0, 2, 3]


def merge(parts):
    pos, nor, idx = [], [], []
    for p, n, i in parts:
        base = len(pos)
        pos += p
        nor += n
        idx += [base + k for k in i]
    return pos, nor, idx


def block(cx, cz, w, h, d, angle_deg, y0=-1.0):
    """An axis-aligned box of w x h x d on the floor, turned about y."""
    t = math.radians(angle_deg)
    ct, st = math.cos(t), math.sin(t)

    def p(x, y, z):
        return [cx + ct * x + st * z, y, cz - st * x + ct * z]

    x0, x1, z0, z1, y1 = -w / 2, w / 2, -d / 2, d / 2, y0 + h
    c = {(i, j, k): p([x0, x1][i], [y0, y1][j], [z0, z1][k]) for i in (0, 1) for j in (0, 1) for k in (0, 1)}
    return merge([
        quad(c[0, 1, 1], c[1, 1, 1], c[1, 1, 0], c[0, 1, 0]),  # top
        quad(c[0, 0, 1], c[1, 0, 1], c[1, 1, 1], c[0, 1, 1]),  # +z
        quad(c[1, 0, 0], c[0, 0, 0], c[0, 1, 0], c[1, 1, 0]),  # -z
        quad(c[1, 0, 1], c[1, 0, 0], c[1, 1, 0], c[1, 1, 1]),  # +x
        quad(c[0, 0, 0], c[0, 0, 1], c[0, 1, 1], c[0, 1, 0]),  # -x
        quad(c[0, 0, 0], c[1, 0, 0], c[1, 0, 1], c[0, 0, 1]),  # bottom
    ])


def sphere(center, radius, rings=32, segments=64, uvs=False):
    """A UV sphere with smooth (exact) normals (and its (u, v) = (j /
    segments, i / rings) coordinates when `uvs`)."""
    pos, nor, idx, tex = [], [], [], []
    for i in range(rings + 1):
        th = math.pi * i / rings
        for j in range(segments + 1):
            ph = 2 * math.pi * j / segments
            n = [math.sin(th) * math.cos(ph), math.cos(th), -math.sin(th) * math.sin(ph)]
            nor.append(n)
            pos.append([center[k] + radius * n[k] for k in range(3)])
            tex.append([j / segments, i / rings])
    for i in range(rings):
        for j in range(segments):
            a = i * (segments + 1) + j
            b = a + segments + 1
            if i > 0:
                idx += [a, b, a + 1]
            if i < rings - 1:
                idx += [a + 1, b, b + 1]
    return (pos, nor, idx, tex) if uvs else (pos, nor, idx)


def cornell_room(g):
    white = g.material("white", WHITE)
    red = g.material("red", RED)
    green = g.material("green", GREEN)
    # Emission = emissiveFactor x strength, with the factor in [0, 1] as glTF requires.
    peak = max(LIGHT)
    light = g.material("light", [0.0, 0.0, 0.0], emission=[c / peak for c in LIGHT], strength=peak)
    g.mesh("floor", *quad([-1, -1, 1], [1, -1, 1], [1, -1, -1], [-1, -1, -1]), white)
    g.mesh("ceiling", *quad([-1, 1, -1], [1, 1, -1], [1, 1, 1], [-1, 1, 1]), white)
    g.mesh("back", *quad([-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1]), white)
    g.mesh("left", *quad([-1, -1, 1], [-1, -1, -1], [-1, 1, -1], [-1, 1, 1]), red)
    g.mesh("right", *quad([1, -1, -1], [1, -1, 1], [1, 1, 1], [1, 1, -1]), green)
    g.mesh("light", *quad([-0.24, 0.99, -0.22], [0.24, 0.99, -0.22], [0.24, 0.99, 0.16], [-0.24, 0.99, 0.16]), light)
    g.camera([0.0, 0.0, 3.9], 39.3077)
    return white


def cornell_box(path):
    g = Gltf()
    white = cornell_room(g)
    g.mesh("short block", *block(0.33, 0.3, 0.6, 0.6, 0.6, -18.0), white)
    g.mesh("tall block", *block(-0.33, -0.3, 0.6, 1.2, 0.6, 15.0), white)
    g.write(path)


def mirror_glass(path):
    g = Gltf()
    cornell_room(g)
    mirror = g.material("mirror", [0.95, 0.95, 0.95], metallic=1.0)
    glass = g.material("glass", [1.0, 1.0, 1.0], transmission=1.0, ior=1.5)
    g.mesh("mirror sphere", *sphere([-0.42, -0.6, -0.3], 0.4), mirror)
    g.mesh("glass sphere", *sphere([0.42, -0.6, 0.25], 0.4), glass)
    g.write(path)


def dense_sphere(path, triangles=None):
    """The Cornell room around a sphere of about `triangles` triangles
    (2,002,012 by default: the 2-million-triangle measurement of
    docs/performance.md, 64 MB; not committed). The scene-size curve of
    docs/performance.md takes 10k to 10M."""
    g = Gltf()
    white = cornell_room(g)
    n = 1001 if triangles is None else max(3, round(math.sqrt(triangles / 2)))
    g.mesh("dense sphere", *sphere([0.0, -0.45, 0.0], 0.5, rings=n, segments=n), white)
    g.write(path)


def contact_shadow(path):
    """A block on the floor and a slab 3 cm above it, seen from above under
    a large ceiling light: contact shadows and a thin gap, where a path's
    segment is shorter than a joint's cell (pipe casting's short segments,
    docs/pipe-casting.md). Not in the suite: `bench/contact-shadow.json`."""
    g = Gltf()
    white = room(g, left=RED, right=WHITE, back=WHITE, light=False)
    ceiling_light(g, 0.45, 0.35)
    g.mesh("block", *block(-0.4, 0.0, 0.55, 0.55, 0.55, 20.0), white)
    g.mesh("slab", *block(0.42, 0.1, 0.7, 0.05, 0.7, -10.0, y0=-0.97), white)
    g.camera([0.0, 0.9, 2.2], 39.3077, pitch_deg=38.0)
    g.write(path)


# ---- The benchmark suite: analogues of the thesis's twelve Appendix A scenes.

BLUE = [0.06, 0.12, 0.55]
YELLOW = [0.75, 0.6, 0.1]
GOLD = [0.8, 0.55, 0.12]
LEAF = [0.12, 0.5, 0.1]


def room(g, left=RED, right=GREEN, back=WHITE, light=True, light_scale=1.0):
    """The Cornell room with its walls recoloured; returns the white material."""
    white = g.material("white", WHITE)
    walls = {}
    for name, color in (("left wall", left), ("right wall", right), ("back wall", back)):
        walls[name] = white if color is WHITE else g.material(name, color)
    g.mesh("floor", *quad([-1, -1, 1], [1, -1, 1], [1, -1, -1], [-1, -1, -1]), white)
    g.mesh("ceiling", *quad([-1, 1, -1], [1, 1, -1], [1, 1, 1], [-1, 1, 1]), white)
    g.mesh("back", *quad([-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1]), walls["back wall"])
    g.mesh("left", *quad([-1, -1, 1], [-1, -1, -1], [-1, 1, -1], [-1, 1, 1]), walls["left wall"])
    g.mesh("right", *quad([1, -1, -1], [1, -1, 1], [1, 1, 1], [1, 1, -1]), walls["right wall"])
    if light:
        ceiling_light(g, 0.24 * light_scale, 0.19 * light_scale)
    g.camera([0.0, 0.0, 3.9], 39.3077)
    return white


def ceiling_light(g, hx, hz, z=-0.03, y=0.99, power=1.0):
    peak = max(LIGHT) * power
    light = g.material("light", [0.0, 0.0, 0.0], emission=[c / max(LIGHT) for c in LIGHT], strength=peak)
    g.mesh("light", *quad([-hx, y, z - hz], [hx, y, z - hz], [hx, y, z + hz], [-hx, y, z + hz]), light)


def material_grid(path):
    """Two rows of spheres of roughness 0, 0.25, 0.5, 0.75 and 1 on a grey
    floor before a grey wall, under a large ceiling light: metals (copper
    base colour) at the back, red dielectrics with their specular layer
    (IOR 1.5) in front."""
    g = Gltf()
    grey = g.material("grey", [0.5, 0.5, 0.5])
    g.mesh("floor", *quad([-3, -1, 3], [3, -1, 3], [3, -1, -3], [-3, -1, -3]), grey)
    g.mesh("back", *quad([-3, -1, -1.6], [3, -1, -1.6], [3, 2, -1.6], [-3, 2, -1.6]), grey)
    light = g.material("light", [0.0, 0.0, 0.0], emission=[1.0, 0.95, 0.85], strength=6.0)
    g.mesh("light", *quad([-1.6, 1.6, -1.2], [1.6, 1.6, -1.2], [1.6, 1.6, 0.4], [-1.6, 1.6, 0.4]), light)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 32, 64))
    for i, r in enumerate([0.0, 0.25, 0.5, 0.75, 1.0]):
        x = -1.2 + 0.6 * i
        metal = g.material(f"metal r{r}", [0.955, 0.638, 0.538], metallic=1.0, roughness=r)
        g.place(f"metal sphere r{r}", ball, metal, (x, -0.75, -0.9), 0.25)
        plastic = g.material(f"dielectric r{r}", [0.6, 0.06, 0.05], roughness=r, layer=True)
        g.place(f"dielectric sphere r{r}", ball, plastic, (x, -0.75, 0.3), 0.25)
    g.camera([0.0, 1.3, 3.4], 34.0, aspect=1.5, pitch_deg=28.0)
    g.write(path)


def rgbe(color):
    """One Radiance RGBE texel (the largest channel's 8-bit mantissa)."""
    m = max(color)
    if m < 1e-32:
        return bytes([0, 0, 0, 0])
    e = math.floor(math.log2(m)) + 1
    scale = 2.0 ** (8 - e)
    return bytes([min(255, int(c * scale)) for c in color] + [e + 128])


def sky(path, width=256, height=128, sun=True):
    """scenes/sky.hdr: an equirectangular sky (Mitsuba's mapping, which
    pipecast's --env follows: u = 0 looks along -z, the centre along +z),
    blue above the horizon brightening towards it, a sun of 2.5 degrees
    radius 35 degrees up towards (-x, +z), warm grey ground below
    (scenes/heldout/sky-clear.hdr is the same sky without its sun)."""
    toward = [-0.5, math.sin(math.radians(35)), 0.65]
    norm = math.sqrt(sum(c * c for c in toward))
    toward = [c / norm for c in toward]
    out = bytearray(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (height, width))
    for y in range(height):
        theta = math.pi * (y + 0.5) / height
        for x in range(width):
            phi = 2 * math.pi * (x + 0.5) / width
            d = [math.sin(theta) * math.sin(phi), math.cos(theta), -math.sin(theta) * math.cos(phi)]
            if d[1] > 0:
                t = 1.0 - d[1]
                color = [0.25 + 0.55 * t, 0.45 + 0.4 * t, 0.9 + 0.1 * t]
            else:
                color = [0.22, 0.19, 0.16]
            if sun and sum(d[k] * toward[k] for k in range(3)) > math.cos(math.radians(2.5)):
                color = [520.0, 480.0, 400.0]
            out += rgbe(color)
    Path(path).write_bytes(bytes(out))


def look_rotation(direction):
    """The quaternion turning -z to the unit `direction` (about the axis
    -z x direction)."""
    norm = math.sqrt(sum(c * c for c in direction))
    d = [c / norm for c in direction]
    axis = [d[1], -d[0], 0.0]  # (-z) x d
    s = math.sqrt(sum(a * a for a in axis))
    angle = math.acos(max(-1.0, min(1.0, -d[2])))
    if s < 1e-9:
        return [0.0, 0.0, 0.0, 1.0]
    h = angle / 2
    return [axis[0] / s * math.sin(h), axis[1] / s * math.sin(h), 0.0, math.cos(h)]


def punctual_lights(path):
    """The Cornell room and blocks without the ceiling light, lit by a warm
    spot light near the ceiling aimed at the tall block and a dim blue point
    light low by the left wall: KHR_lights_punctual only."""
    g = Gltf()
    white = room(g, light=False)
    g.mesh("short block", *block(0.33, 0.3, 0.6, 0.6, 0.6, -18.0), white)
    g.mesh("tall block", *block(-0.33, -0.3, 0.6, 1.2, 0.6, 15.0), white)
    spot_at = [0.55, 0.9, 0.5]
    target = [-0.33, -0.3, -0.3]
    aim = [target[k] - spot_at[k] for k in range(3)]
    g.light("spot", "spot", [1.0, 0.85, 0.6], 6.0, spot_at, look_rotation(aim), cone=(18.0, 32.0))
    g.light("point", "point", [0.4, 0.55, 1.0], 0.8, [-0.8, -0.75, 0.6])
    g.write(path)


def textured(path):
    """glTF textures: the Cornell room with a checkered floor (a 16 x 16
    base-colour texture repeated 4 times, sRGB), a metal sphere whose
    metallic-roughness texture bands it from mirror-like to rough (green
    0.05 to 0.9 by latitude; blue: metallic 1, a dielectric band), and a
    dielectric sphere whose base colour is a 32 x 16 map of stripes with an
    emissive texture lighting a band of it, read through
    KHR_texture_transform (scaled 2 x around). The floor's tiles are
    bevelled by a 32 x 32 normal map (tangents left to the renderer's
    MikkTSpace), and a screen perforated by a 16 x 16 alpha-MASK texture of
    round holes stands by the back wall."""
    g = Gltf()
    white = room(g)
    checker = [(230, 225, 210) if (x // 2 + y // 2) % 2 == 0 else (40, 60, 120) for y in range(16) for x in range(16)]
    floor_tex = g.texture("checker", 16, 16, checker, nearest=True)
    floor = g.material("checkered floor", [1.0, 1.0, 1.0])
    g.doc["materials"][floor]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": floor_tex}

    def bevel(i):
        """The tangent-space slope across a tile of 4 texels: its first
        texel leans back, its last forward, the rest flat."""
        return {0: -0.45, 3: 0.45}.get(i % 4, 0.0)

    normals = []
    for y in range(32):
        for x in range(32):
            # +x along u; +y up the image, so a tile's top row leans up.
            n = [bevel(x), -bevel(y), 1.0]
            norm = math.sqrt(sum(c * c for c in n))
            normals.append(tuple(round(255 * (0.5 + 0.5 * c / norm)) for c in n))
    g.doc["materials"][floor]["normalTexture"] = {"index": g.texture("tile bevels", 32, 32, normals, nearest=True)}
    corners = [[-1, -0.999, 1], [1, -0.999, 1], [1, -0.999, -1], [-1, -0.999, -1]]
    floor_geo = g.geometry(corners, [[0, 1, 0]] * 4, [0, 1, 2, 0, 2, 3], [[0, 4], [4, 4], [4, 0], [0, 0]])
    g.place("checkered floor", floor_geo, floor)
    bands = []
    for y in range(16):
        rough = int(255 * (0.05 + 0.85 * y / 15))
        metal = 0 if 6 <= y <= 8 else 255
        bands += [(0, rough, metal)] * 4
    mr_tex = g.texture("roughness bands", 4, 16, bands)
    metal = g.material("banded metal", [0.95, 0.8, 0.55], metallic=1.0, roughness=1.0)
    g.doc["materials"][metal]["pbrMetallicRoughness"]["metallicRoughnessTexture"] = {"index": mr_tex}
    g.place("banded metal sphere", g.geometry(*sphere([0, 0, 0], 1.0, 32, 64, uvs=True)), metal,
            (-0.45, -0.6, -0.2), 0.4)
    stripes = [(220, 60, 40) if (x // 4) % 2 == 0 else (240, 200, 60) for y in range(16) for x in range(32)]
    stripe_tex = g.texture("stripes", 32, 16, stripes)
    glow = [(255, 160, 60) if 7 <= y <= 8 else (0, 0, 0) for y in range(16) for x in range(32)]
    glow_tex = g.texture("glowing band", 32, 16, glow)
    scaled = {"KHR_texture_transform": {"scale": [2.0, 1.0]}}
    ball = g.material("striped ball", [1.0, 1.0, 1.0], emission=[1.0, 1.0, 1.0], strength=3.0, layer=True,
                      roughness=0.4)
    m = g.doc["materials"][ball]
    m["pbrMetallicRoughness"]["baseColorTexture"] = {"index": stripe_tex, "extensions": scaled}
    m["emissiveTexture"] = {"index": glow_tex, "extensions": scaled}
    g.extensions.add("KHR_texture_transform")
    g.place("striped sphere", g.geometry(*sphere([0, 0, 0], 1.0, 32, 64, uvs=True)), ball, (0.45, -0.65, 0.25), 0.35)
    holes = []
    for y in range(16):
        for x in range(16):
            d2 = ((x % 4) - 1.5) ** 2 + ((y % 4) - 1.5) ** 2
            holes.append((200, 205, 215, 0 if d2 < 2.0 else 255))
    screen = g.material("perforated screen", [1.0, 1.0, 1.0])
    m = g.doc["materials"][screen]
    m["doubleSided"] = True
    m["pbrMetallicRoughness"]["baseColorTexture"] = {"index": g.texture("holes", 16, 16, holes, nearest=True)}
    m["alphaMode"] = "MASK"
    corners = [[-0.2, -1.0, -0.75], [0.7, -1.0, -0.75], [0.7, 0.1, -0.75], [-0.2, 0.1, -0.75]]
    screen_geo = g.geometry(corners, [[0, 0, 1]] * 4, [0, 1, 2, 0, 2, 3], [[0, 3], [3, 3], [3, 0], [0, 0]])
    g.place("perforated screen", screen_geo, screen)
    g.write(path)


def s01_red_room_mirror(path):
    """The corner of a red room with a blue-tinged wall mirror."""
    g = Gltf()
    white = room(g, left=RED, right=WHITE, back=RED)
    mirror = g.material("blue-tinged mirror", [0.75, 0.82, 0.95], metallic=1.0)
    # The mirror hangs just off the right wall, facing the red wall.
    g.mesh("wall mirror", *quad([0.99, -0.55, 0.3], [0.99, -0.55, -0.8], [0.99, 0.55, -0.8], [0.99, 0.55, 0.3]), mirror)
    g.mesh("block", *block(-0.35, -0.35, 0.5, 0.7, 0.5, 20.0), white)
    g.write(path)


def s02_diffuse_spheres(path):
    """Diffuse spheres between red and blue walls (colour bleeding)."""
    g = Gltf()
    white = room(g, left=RED, right=BLUE)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 24, 48))
    g.place("left sphere", ball, white, (-0.45, -0.65, -0.2), 0.35)
    g.place("right sphere", ball, white, (0.45, -0.65, 0.15), 0.35)
    g.place("small sphere", ball, white, (0.0, -0.82, 0.55), 0.18)
    g.write(path)


def s04_coloured_glass(path):
    """Coloured glass spheres casting caustics on the floor, lit from the side."""
    g = Gltf()
    room(g, light=False)
    peak = max(LIGHT) * 2.0
    light = g.material("light", [0.0, 0.0, 0.0], emission=[c / max(LIGHT) for c in LIGHT], strength=peak)
    # A small light high on the left wall, facing right and down.
    g.mesh("light", *quad([-0.99, 0.5, 0.2], [-0.99, 0.5, -0.2], [-0.99, 0.85, -0.2], [-0.99, 0.85, 0.2]), light)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 32, 64))
    for name, color, x, z in (("red glass", [1.0, 0.35, 0.35], -0.45, 0.1), ("green glass", [0.4, 1.0, 0.45], 0.05, -0.3),
                              ("blue glass", [0.4, 0.5, 1.0], 0.5, 0.2)):
        glass = g.material(name, color, transmission=1.0, ior=1.5)
        g.place(name, ball, glass, (x, -0.72, z), 0.28)
    g.write(path)


def s05_still_life(path):
    """A sphere on a shelf, lit from above, its shaded side lit by the shelf."""
    g = Gltf()
    white = room(g, left=WHITE, right=WHITE, light=False)
    ceiling_light(g, 0.2, 0.2, z=-0.5)
    wood = g.material("shelf", [0.55, 0.35, 0.18])
    g.mesh("shelf", *block(0.0, -0.55, 1.6, 0.06, 0.9, 0.0, y0=-0.2), wood)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 32, 64))
    orange = g.material("sphere", [0.8, 0.45, 0.2])
    g.place("sphere", ball, orange, (0.25, 0.16, -0.45), 0.3)
    g.mesh("pedestal", *block(-0.5, -0.5, 0.3, 0.8, 0.3, 30.0), white)
    g.write(path)


def s06_stacked_spheres(path):
    """Gold and green spheres stacked under a large diffuse light."""
    g = Gltf()
    room(g, left=WHITE, right=WHITE, light=False)
    ceiling_light(g, 0.6, 0.6, power=0.25)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 32, 64))
    gold = g.material("gold", GOLD)
    green = g.material("green", LEAF)
    g.place("bottom left", ball, gold, (-0.31, -0.7, 0.0), 0.3)
    g.place("bottom right", ball, green, (0.31, -0.7, 0.0), 0.3)
    g.place("top", ball, gold, (0.0, -0.2, 0.0), 0.3)
    g.write(path)


def s07_indirect_spheres(path):
    """Coloured spheres that the light never sees: it shines onto the ceiling."""
    g = Gltf()
    room(g, left=WHITE, right=WHITE, light=False)
    white = g.doc["materials"].index(next(m for m in g.doc["materials"] if m["name"] == "white"))
    peak = max(LIGHT) * 3.0
    light = g.material("light", [0.0, 0.0, 0.0], emission=[c / max(LIGHT) for c in LIGHT], strength=peak)
    # An upward-facing light on top of a screen hides behind it.
    g.mesh("screen", *block(0.0, -0.75, 1.2, 1.1, 0.08, 0.0), white)
    g.mesh("light", *quad([-0.5, 0.105, -0.78], [-0.5, 0.105, -0.72], [0.5, 0.105, -0.72], [0.5, 0.105, -0.78]), light)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 24, 48))
    for i, (name, color) in enumerate((("red", RED), ("yellow", YELLOW), ("blue", BLUE))):
        m = g.material(name + " sphere", color)
        g.place(name + " sphere", ball, m, (-0.5 + 0.5 * i, -0.78, 0.35), 0.22)
    g.write(path)


def s08_boxes(path):
    """Boxes in a room with coloured walls."""
    g = Gltf()
    white = room(g, left=BLUE, right=YELLOW, back=WHITE)
    g.mesh("box 1", *block(0.4, 0.25, 0.5, 0.5, 0.5, -25.0), white)
    g.mesh("box 2", *block(-0.4, -0.35, 0.45, 1.1, 0.45, 20.0), white)
    red = g.material("red box", RED)
    g.mesh("box 3", *block(-0.3, 0.45, 0.3, 0.3, 0.3, 45.0), red)
    g.write(path)


def s09_dense_mesh(path):
    """A mesh of 819,200 triangles in the Cornell room, generated by pipecast's
    loader from the file's `extras` (scripts/make_scenes.py keeps the file
    small); pass a real mesh (the Stanford dragon) with `pipecast render`."""
    g = Gltf()
    white = room(g)
    jade = g.material("knot", [0.3, 0.6, 0.4])
    g.doc["scenes"][0]["extras"] = {"pipecast_procedural": [{
        "mesh": "torus-knot", "triangles": 819200, "material": jade,
        "center": [0.0, -0.3, 0.0], "radius": 0.55}]}
    g.mesh("plinth", *block(0.0, 0.0, 0.5, 0.12, 0.5, 0.0), white)
    g.write(path)


def s10_flipped_mesh(path):
    """A mesh seen flipped through a glass sphere that also reflects."""
    g = Gltf()
    white = room(g)
    glass = g.material("glass", [1.0, 1.0, 1.0], transmission=1.0, ior=1.5)
    mirror = g.material("mirror", [0.9, 0.9, 0.9], metallic=1.0)
    g.mesh("glass sphere", *sphere([0.0, -0.45, 0.45], 0.42), glass)
    g.mesh("mirror sphere", *sphere([0.62, -0.78, -0.55], 0.22, 24, 48), mirror)
    red = g.material("figure", [0.7, 0.15, 0.1])
    # A figure behind the sphere: a box body and a ball head, upside down through the glass.
    g.mesh("body", *block(0.0, -0.6, 0.3, 0.55, 0.2, 10.0), red)
    g.mesh("head", *sphere([0.0, -0.22, -0.6], 0.16, 24, 48), white)
    g.write(path)


def s11_complicated_shadow(path):
    """Spheres casting a complicated shadow from a large area light; light depth 2."""
    g = Gltf()
    white = room(g, left=WHITE, right=WHITE, light=False)
    ceiling_light(g, 0.7, 0.7, power=0.3)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 12, 24))
    for i in range(5):
        for j in range(5):
            x, z = -0.6 + 0.3 * i, -0.6 + 0.3 * j
            y = -0.35 + 0.12 * ((i * 3 + j * 7) % 5)
            g.place(f"sphere {i} {j}", ball, white, (x, y, z), 0.1)
    g.write(path)


def s12_slit(path):
    """Spheres lit by an area light seen only through a slit."""
    g = Gltf()
    white = room(g, left=WHITE, right=WHITE, light=False)
    peak = max(LIGHT) * 2.0
    light = g.material("light", [0.0, 0.0, 0.0], emission=[c / max(LIGHT) for c in LIGHT], strength=peak)
    # A wall across the upper left corner with a horizontal slit; the light behind it faces right.
    g.mesh("light", *quad([-0.99, 0.3, 0.8], [-0.99, 0.3, -0.8], [-0.99, 0.9, -0.8], [-0.99, 0.9, 0.8]), light)
    g.mesh("baffle low", *block(-0.7, 0.0, 0.04, 0.6, 2.0, 0.0, y0=0.0), white)
    g.mesh("baffle high", *block(-0.7, 0.0, 0.04, 0.35, 2.0, 0.0, y0=0.65), white)
    # Closing the light's bay at the front, so that the camera does not see into it.
    g.mesh("bay front", *quad([-0.99, 0.0, 0.99], [-0.7, 0.0, 0.99], [-0.7, 1.0, 0.99], [-0.99, 1.0, 0.99]), white)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 24, 48))
    for name, color, x, z in (("grey", [0.7, 0.7, 0.7], 0.0, 0.0), ("red", RED, 0.45, -0.4), ("blue", BLUE, 0.35, 0.45)):
        m = g.material(name + " sphere", color)
        g.place(name + " sphere", ball, m, (x, -0.75, z), 0.25)
    g.write(path)



# The held-out set (scenes/heldout, bench/heldout.json): four scenes unlike
# the suite's, which no default was ever tuned on. Each is lit in a way the
# suite is not: the sun and the sky through a window, an environment alone,
# a light at the far end of a long corridor, and many small lights.

def turn(yaw_deg, pitch_deg):
    """The quaternion turning -z by pitch_deg up about x, then yaw_deg to
    the left about y (no roll)."""
    y, x = math.radians(yaw_deg) / 2, math.radians(pitch_deg) / 2
    qy = [0.0, math.sin(y), 0.0, math.cos(y)]
    qx = [math.sin(x), 0.0, 0.0, math.cos(x)]
    (ax, ay, az, aw), (bx, by, bz, bw) = qy, qx
    return [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz]


def aim(g, position, target, yfov_deg):
    """The camera at `position` looking at `target`, upright."""
    d = [target[k] - position[k] for k in range(3)]
    yaw = math.degrees(math.atan2(-d[0], -d[2]))
    pitch = math.degrees(math.atan2(d[1], math.hypot(d[0], d[2])))
    g.camera(list(position), yfov_deg)
    for node in g.doc["nodes"]:
        if node.get("camera") == 0:
            node["rotation"] = turn(yaw, pitch)


def box_room(g, x0, x1, y0, y1, z0, z1, materials, skip=()):
    """The six inward-facing walls of an axis-aligned room (`materials`: a
    dict of floor, ceiling, left, right, back, front to material, each
    default `materials["walls"]`), leaving out the names in `skip`."""
    walls = {
        "floor": quad([x0, y0, z1], [x1, y0, z1], [x1, y0, z0], [x0, y0, z0]),
        "ceiling": quad([x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1]),
        "back": quad([x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0]),
        "front": quad([x1, y0, z1], [x0, y0, z1], [x0, y1, z1], [x1, y1, z1]),
        "left": quad([x0, y0, z1], [x0, y0, z0], [x0, y1, z0], [x0, y1, z1]),
        "right": quad([x1, y0, z0], [x1, y0, z1], [x1, y1, z1], [x1, y1, z0]),
    }
    for name, geometry in walls.items():
        if name not in skip:
            g.mesh(name, *geometry, materials.get(name, materials["walls"]))


def lathe(profile, segments=48):
    """A surface of revolution about +y of the (radius, height) `profile`,
    bottom to top, with smooth normals from the profile's tangents."""
    pos, nor, idx = [], [], []
    for i, (r, y) in enumerate(profile):
        a, b = profile[max(i - 1, 0)], profile[min(i + 1, len(profile) - 1)]
        dr, dy = b[0] - a[0], b[1] - a[1]
        length = math.hypot(dr, dy)
        nr, ny = dy / length, -dr / length
        for j in range(segments + 1):
            ph = 2 * math.pi * j / segments
            c, s = math.cos(ph), -math.sin(ph)
            pos.append([r * c, y, r * s])
            nor.append([nr * c, ny, nr * s])
    for i in range(len(profile) - 1):
        for j in range(segments):
            a = i * (segments + 1) + j
            b = a + segments + 1
            idx += [a, a + 1, b + 1, a, b + 1, b]
    return pos, nor, idx


def faceted(pos, nor, idx):
    """The triangle list with flat normals (each triangle its own three
    corners): a light whose shading normals are its geometric ones, which
    every renderer takes for the side that emits."""
    out_p, out_n = [], []
    for t in range(0, len(idx), 3):
        a, b, c = (pos[i] for i in idx[t:t + 3])
        e1 = [b[k] - a[k] for k in range(3)]
        e2 = [c[k] - a[k] for k in range(3)]
        n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]]
        length = math.sqrt(sum(x * x for x in n))
        out_p += [a, b, c]
        out_n += [[x / length for x in n]] * 3
    return out_p, out_n, list(range(len(out_p)))


def h1_sunlit_room(path):
    """A room lit by the sun and a clear sky through one window in its
    left wall: a sharp patch of sunlight on the floor, everything else
    lit by what it throws about (scenes/heldout/sky-clear.hdr, no sun in
    it: the sun is a directional light)."""
    g = Gltf()
    plaster = g.material("plaster", [0.78, 0.75, 0.7])
    wood = g.material("floor", [0.42, 0.27, 0.16])
    box_room(g, -2.0, 2.0, 0.0, 2.8, -4.0, 2.0, {"walls": plaster, "floor": wood}, skip=("left",))
    # The left wall around a window 2 m wide and 1.4 m high.
    for name, corners in (
            ("wall below", ([-2, 0, 2], [-2, 0, -4], [-2, 0.8, -4], [-2, 0.8, 2])),
            ("wall above", ([-2, 2.2, 2], [-2, 2.2, -4], [-2, 2.8, -4], [-2, 2.8, 2])),
            ("wall behind", ([-2, 0.8, -2.5], [-2, 0.8, -4], [-2, 2.2, -4], [-2, 2.2, -2.5])),
            ("wall before", ([-2, 0.8, 2], [-2, 0.8, -0.5], [-2, 2.2, -0.5], [-2, 2.2, 2]))):
        g.mesh(name, *quad(*corners), plaster)
    fabric = g.material("sofa", [0.2, 0.3, 0.5])
    g.mesh("sofa seat", *block(1.4, -2.2, 0.9, 0.45, 2.2, 0.0, y0=0.0), fabric)
    g.mesh("sofa back", *block(1.8, -2.2, 0.2, 0.9, 2.2, 0.0, y0=0.0), fabric)
    oak = g.material("table", [0.55, 0.4, 0.25])
    g.mesh("table top", *block(0.0, -1.8, 1.2, 0.05, 0.8, 10.0, y0=0.7), oak)
    for dx, dz in ((-0.5, -0.3), (0.5, -0.3), (-0.5, 0.3), (0.5, 0.3)):
        g.mesh("table leg", *block(dx, -1.8 + dz, 0.05, 0.7, 0.05, 0.0, y0=0.0), oak)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 24, 48))
    glaze = g.material("bowl", [0.8, 0.2, 0.1], roughness=0.3, layer=True)
    g.place("bowl", ball, glaze, (0.1, 0.87, -1.8), 0.12)
    # The sun: 35 degrees up, shining in through the window and down onto the floor.
    g.light("sun", "directional", [1.0, 0.93, 0.8], 7.0, [0.0, 2.0, 0.0], look_rotation([0.78, -0.57, -0.26]))
    aim(g, [1.6, 1.5, 1.7], [-1.2, 0.9, -2.0], 62.0)
    g.write(path)


def studio(path, width=256, height=128):
    """scenes/heldout/studio.hdr: a dark studio (Mitsuba's equirectangular
    mapping, as `sky`): a large warm key softbox high towards (-x, +z),
    behind a camera looking down -z, a cool fill low towards +x, a strip
    light overhead, a dim floor."""
    out = bytearray(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (height, width))
    for y in range(height):
        theta = math.pi * (y + 0.5) / height
        elevation = 90.0 - math.degrees(theta)
        for x in range(width):
            azimuth = math.degrees(2 * math.pi * (x + 0.5) / width) - 180.0  # 0 along +z
            color = [0.05, 0.05, 0.055] if elevation > 0 else [0.03, 0.028, 0.025]
            if 20.0 < elevation < 55.0 and 25.0 < azimuth < 70.0:
                color = [9.0, 8.0, 6.5]
            elif 5.0 < elevation < 30.0 and -110.0 < azimuth < -70.0:
                color = [1.6, 2.0, 2.6]
            elif elevation > 75.0 and abs(azimuth) < 100.0 and math.cos(math.radians(azimuth)) > 0.9:
                color = [4.0, 4.0, 4.0]
            out += rgbe(color)
    Path(path).write_bytes(bytes(out))


def h2_glossy_still_life(path):
    """A glossy still life on a table top under scenes/heldout/studio.hdr
    alone: a green glazed vase, a rough gold sphere, a brushed silver
    block, a glass sphere and a red clay cup, on a dark grey top."""
    g = Gltf()
    top = g.material("table top", [0.12, 0.12, 0.13], roughness=0.5, layer=True)
    g.mesh("table top", *quad([-3, 0, 3], [3, 0, 3], [3, 0, -3], [-3, 0, -3]), top)
    vase = lathe([(0.0, 0.0), (0.16, 0.0), (0.21, 0.08), (0.24, 0.22), (0.2, 0.42), (0.1, 0.58), (0.09, 0.68),
                  (0.13, 0.76)])
    glaze = g.material("vase", [0.08, 0.45, 0.2], roughness=0.15, layer=True)
    g.place("vase", g.geometry(*vase), glaze, (-0.35, 0.0, -0.3))
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 32, 64))
    gold = g.material("gold", [1.0, 0.78, 0.34], metallic=1.0, roughness=0.35)
    g.place("gold sphere", ball, gold, (0.3, 0.22, -0.45), 0.22)
    glass = g.material("glass", [1.0, 1.0, 1.0], transmission=1.0, ior=1.5)
    g.place("glass sphere", ball, glass, (0.05, 0.12, 0.25), 0.12)
    silver = g.material("silver", [0.95, 0.93, 0.88], metallic=1.0, roughness=0.12)
    g.mesh("silver block", *block(0.62, 0.1, 0.28, 0.2, 0.28, 35.0, y0=0.0), silver)
    cup = lathe([(0.0, 0.0), (0.07, 0.0), (0.09, 0.02), (0.1, 0.14), (0.095, 0.15), (0.085, 0.03), (0.0, 0.03)])
    clay = g.material("cup", [0.6, 0.2, 0.1])
    g.place("cup", g.geometry(*cup), clay, (-0.55, 0.0, 0.3))
    aim(g, [0.3, 1.25, 3.1], [0.05, 0.22, -0.1], 36.0)
    g.write(path)


def h3_corridor(path):
    """A corridor 18 m long lit only by a bright panel at its far end,
    with pillars and ceiling beams every 3 m: seen from the other end,
    most of it is lit by light that has bounced many times."""
    g = Gltf()
    plaster = g.material("plaster", [0.75, 0.72, 0.66])
    tiles = g.material("floor", [0.55, 0.55, 0.52])
    box_room(g, -1.0, 1.0, 0.0, 2.6, -18.0, 1.0, {"walls": plaster, "floor": tiles})
    stone = g.material("pillars", [0.45, 0.5, 0.62])
    for z in (-2.0, -5.0, -8.0, -11.0, -14.0):
        for x in (-0.86, 0.86):
            g.mesh("pillar", *block(x, z, 0.28, 2.6, 0.3, 0.0, y0=0.0), stone)
        g.mesh("beam", *block(0.0, z, 2.0, 0.25, 0.3, 0.0, y0=2.35), stone)
    door = g.material("door", [0.35, 0.2, 0.1])
    g.mesh("door", *quad([0.99, 0.0, -6.0], [0.99, 0.0, -7.0], [0.99, 2.0, -7.0], [0.99, 2.0, -6.0]), door)
    light = g.material("end panel", [0.0, 0.0, 0.0], emission=[1.0, 0.92, 0.8], strength=12.0)
    g.mesh("end panel", *quad([-0.8, 0.2, -17.98], [0.8, 0.2, -17.98], [0.8, 2.4, -17.98], [-0.8, 2.4, -17.98]), light)
    aim(g, [0.3, 1.55, 0.5], [0.0, 1.2, -18.0], 50.0)
    g.write(path)


def h4_many_lights(path):
    """A room lit only by 64 small coloured bulbs hanging at different
    heights, over boxes and a metal sphere: many lights, each small."""
    g = Gltf()
    plaster = g.material("plaster", [0.7, 0.7, 0.7])
    floor = g.material("floor", [0.3, 0.25, 0.22])
    box_room(g, -3.0, 3.0, 0.0, 3.0, -4.0, 2.0, {"walls": plaster, "floor": floor})
    bulb = g.geometry(*faceted(*sphere([0, 0, 0], 1.0, 6, 12)))
    palette = [[1.0, 0.8, 0.55], [0.75, 0.85, 1.0], [1.0, 0.55, 0.2], [0.3, 0.9, 0.8], [0.95, 0.4, 0.8]]
    for i in range(8):
        for j in range(8):
            k = i * 8 + j
            x = -2.6 + 5.2 * (i + 0.5 + 0.3 * math.sin(k * 2.1)) / 8
            z = -3.6 + 4.4 * (j + 0.5 + 0.3 * math.cos(k * 1.7)) / 8
            y = 1.9 + 0.8 * ((k * 37) % 11) / 10
            light = g.material(f"bulb {k}", [0.0, 0.0, 0.0], emission=palette[k % 5], strength=12.0)
            g.place(f"bulb {k}", bulb, light, (x, y, z), 0.04)
    white = g.material("boxes", [0.8, 0.8, 0.78])
    g.mesh("box a", *block(-1.2, -2.0, 0.8, 0.8, 0.8, 25.0, y0=0.0), white)
    g.mesh("box b", *block(1.3, -1.2, 0.6, 1.3, 0.6, -15.0, y0=0.0), white)
    g.mesh("box c", *block(0.2, -3.0, 1.4, 0.4, 0.7, 5.0, y0=0.0), white)
    ball = g.geometry(*sphere([0, 0, 0], 1.0, 32, 64))
    steel = g.material("steel", [0.8, 0.8, 0.82], metallic=1.0, roughness=0.2)
    g.place("steel sphere", ball, steel, (0.0, 0.45, -1.0), 0.45)
    aim(g, [0.0, 1.6, 1.8], [0.0, 1.0, -3.0], 62.0)
    g.write(path)


HELDOUT = [
    (h1_sunlit_room, 8, 0.0, "the sun and a clear sky through a window (a directional light and an environment)",
     "sky-clear.hdr"),
    (h2_glossy_still_life, 8, 0.0, "a glossy still life under a studio environment alone", "studio.hdr"),
    (h3_corridor, 10, 2.0, "a long corridor lit by a panel at its far end", None),
    (h4_many_lights, 8, 0.0, "a room lit by 64 small coloured bulbs", None),
]


def write_heldout(root):
    """scenes/heldout: the held-out scenes, their environments and
    bench/heldout.json, the manifest `pipecast bench --suite` reads."""
    (root / "heldout").mkdir(exist_ok=True)
    sky(root / "heldout" / "sky-clear.hdr", sun=False)
    studio(root / "heldout" / "studio.hdr")
    scenes = []
    for number, (make, depth, exposure, what, env) in enumerate(HELDOUT, 1):
        name = f"{number:02}-" + make.__name__[3:].replace("_", "-") + ".gltf"
        make(root / "heldout" / name)
        entry = {"file": f"../scenes/heldout/{name}", "depth": depth, "exposure": exposure, "thesis": what}
        if env:
            entry["env"] = f"../scenes/heldout/{env}"
            entry["env_rotate"] = 0.0
        scenes.append(entry)
    manifest = root.parent / "bench" / "heldout.json"
    manifest.write_text(json.dumps({"scenes": scenes}, indent=1) + "\n")

# Scene 3 is scenes/mirror-glass.gltf itself.
SUITE = [s01_red_room_mirror, s02_diffuse_spheres, s04_coloured_glass, s05_still_life,
         s06_stacked_spheres, s07_indirect_spheres, s08_boxes, s09_dense_mesh, s10_flipped_mesh,
         s11_complicated_shadow, s12_slit]

# The suite as `pipecast bench` reads it (scenes/suite/suite.json): file
# (relative to scenes/suite), light depth, preview exposure, and the thesis's
# Appendix A scene it stands for.
MANIFEST = [
    ("01-red-room-mirror.gltf", 8, 0.0, "A.1 the corner of a red room with a blue-tinged wall mirror"),
    ("02-diffuse-spheres.gltf", 8, 0.0, "A.2 diffuse spheres between red and blue walls"),
    ("../mirror-glass.gltf", 10, 0.0, "A.3 a mirror sphere shining through a glass sphere (two caustics)"),
    ("04-coloured-glass.gltf", 10, 0.0, "A.4 coloured glass spheres casting caustics on the floor"),
    ("05-still-life.gltf", 8, 0.0, "A.5 a still life: a sphere on a shelf, lit partly by the shelf"),
    ("06-stacked-spheres.gltf", 8, 0.0, "A.6 gold and green stacked spheres under a diffuse light"),
    ("07-indirect-spheres.gltf", 10, 1.0, "A.7 coloured spheres that the light never sees directly"),
    ("08-boxes.gltf", 8, 0.0, "A.8 boxes in a room with coloured walls"),
    ("09-dense-mesh.gltf", 6, 0.0, "A.9 a mesh of 819,200 triangles (the thesis: the Stanford dragon)"),
    ("10-flipped-mesh.gltf", 12, 0.0, "A.10 a figure seen flipped through a glass sphere, beside a mirror sphere"),
    ("11-complicated-shadow.gltf", 2, 0.0, "A.11 spheres casting a complicated shadow from a large area light"),
    ("12-slit.gltf", 8, 0.0, "A.12 spheres lit by an area light seen only through a slit"),
    ("../material-grid.gltf", 8, 0.0, "(not in the thesis) rough copper and layered red dielectric spheres, "
     "roughness 0 to 1 (glTF metallic-roughness)"),
    ("../punctual-lights.gltf", 8, 0.0, "(not in the thesis) the Cornell room lit only by a spot and a point "
     "light (KHR_lights_punctual)"),
    ("../textured.gltf", 8, 0.0, "(not in the thesis) glTF textures: a checkered, normal-mapped floor, a metal "
     "sphere banded by its metallic-roughness texture, a striped sphere with an emissive band, an alpha-MASK "
     "perforated screen"),
]


def write_manifest(path):
    scenes = [{"file": f, "depth": d, "exposure": e, "thesis": t} for f, d, e, t in MANIFEST]
    # Scene 16: the material grid under the sky (its ceiling light as well).
    scenes.append({"file": "../material-grid.gltf", "depth": 8, "exposure": 0.0,
                   "thesis": "(not in the thesis) the material grid under scenes/sky.hdr turned 30 degrees "
                             "(the environment's importance sampling with the glossy spheres)",
                   "env": "../sky.hdr", "env_rotate": 30.0})
    Path(path).write_text(json.dumps({"scenes": scenes}, indent=1) + "\n")


if __name__ == "__main__":
    import sys

    if len(sys.argv) in (3, 4) and sys.argv[1] == "--dense-sphere":
        dense_sphere(sys.argv[2], *(int(a) for a in sys.argv[3:]))
    else:
        root = Path(__file__).resolve().parent.parent / "scenes"
        cornell_box(root / "cornell-box.gltf")
        mirror_glass(root / "mirror-glass.gltf")
        contact_shadow(root / "contact-shadow.gltf")
        material_grid(root / "material-grid.gltf")
        punctual_lights(root / "punctual-lights.gltf")
        sky(root / "sky.hdr")
        textured(root / "textured.gltf")
        (root / "suite").mkdir(exist_ok=True)
        for make in SUITE:
            make(root / "suite" / (make.__name__[1:].replace("_", "-", 1).replace("_", "-") + ".gltf"))
        write_manifest(root / "suite" / "suite.json")
        write_heldout(root)
