#!/usr/bin/env python3
"""Writes pipecast's bundled glTF scenes into scenes/.

Each scene is one self-contained .gltf (its buffer embedded as a data URI),
so the default scene can live inside the binary. Run from the repository
root: python3 scripts/make_scenes.py
(`--dense-sphere OUT.gltf` writes the 2-million-triangle measurement scene.)
"""
import base64
import json
import math
import struct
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

    def material(self, name, color, emission=None, strength=1.0, metallic=0.0, transmission=0.0, ior=None):
        m = {
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorFactor": color + [1.0],
                "metallicFactor": metallic,
                "roughnessFactor": 0.0 if metallic > 0 else 1.0,
            },
        }
        ext = {}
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

    def mesh(self, name, positions, normals, indices, material):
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
        self.doc["meshes"].append({"name": name, "primitives": [
            {"attributes": {"POSITION": n - 3, "NORMAL": n - 2}, "indices": n - 1, "material": material}]})
        self.doc["nodes"].append({"name": name, "mesh": len(self.doc["meshes"]) - 1})
        self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)

    def camera(self, position, yfov_deg, aspect=1.0):
        self.doc["cameras"] = [{"type": "perspective", "perspective": {
            "yfov": math.radians(yfov_deg), "aspectRatio": aspect, "znear": 0.01}}]
        self.doc["nodes"].append({"name": "camera", "camera": 0, "translation": position})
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


def sphere(center, radius, rings=32, segments=64):
    """A UV sphere with smooth (exact) normals."""
    pos, nor, idx = [], [], []
    for i in range(rings + 1):
        th = math.pi * i / rings
        for j in range(segments + 1):
            ph = 2 * math.pi * j / segments
            n = [math.sin(th) * math.cos(ph), math.cos(th), -math.sin(th) * math.sin(ph)]
            nor.append(n)
            pos.append([center[k] + radius * n[k] for k in range(3)])
    for i in range(rings):
        for j in range(segments):
            a = i * (segments + 1) + j
            b = a + segments + 1
            if i > 0:
                idx += [a, b, a + 1]
            if i < rings - 1:
                idx += [a + 1, b, b + 1]
    return pos, nor, idx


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


def dense_sphere(path):
    """The Cornell room around a sphere of 2,002,012 triangles: the
    2-million-triangle measurement of docs/performance.md (64 MB, not
    committed)."""
    g = Gltf()
    white = cornell_room(g)
    g.mesh("dense sphere", *sphere([0.0, -0.45, 0.0], 0.5, rings=1001, segments=1001), white)
    g.write(path)


if __name__ == "__main__":
    import sys

    if len(sys.argv) == 3 and sys.argv[1] == "--dense-sphere":
        dense_sphere(sys.argv[2])
    else:
        root = Path(__file__).resolve().parent.parent / "scenes"
        cornell_box(root / "cornell-box.gltf")
        mirror_glass(root / "mirror-glass.gltf")
