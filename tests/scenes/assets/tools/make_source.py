#!/usr/bin/env python3
"""Writes source.gltf, the uncompressed model that the tool-made fixtures here come from.

Two materials and a two-level hierarchy: a root node "rock" (translation [0.5, -1.2, 0.3],
30 degrees about +Z, scale 1.5) with a smooth UV sphere of radius 1 (6 bands, 12 sectors,
with normals, UNSIGNED_SHORT indices), and its child "block" (translation [0, 1.5, 0],
scale [0.5, 0.25, 0.5]) with a flat-shaded box whose local corners are [2, 2, 2] and
[3, 3.5, 2.5], so that quantizers must encode an offset as well as a scale.
instances.gltf holds the box alone under four nodes (see the end of this script).
Run: python3 make_source.py
"""
import base64, json, math, struct

def sphere(bands, sectors):
    pos, nrm, idx = [], [], []
    for i in range(bands + 1):
        th = math.pi * i / bands
        for j in range(sectors + 1):
            ph = 2 * math.pi * j / sectors
            n = (math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph))
            pos.append(n)
            nrm.append(n)
    for i in range(bands):
        for j in range(sectors):
            a = i * (sectors + 1) + j
            b = a + sectors + 1
            if i != 0:
                idx += [a, a + 1, b]
            if i != bands - 1:
                idx += [a + 1, b + 1, b]
    return pos, nrm, idx

def box(lo, hi):
    pos, nrm, idx = [], [], []
    for axis in range(3):
        for side in (0, 1):
            n = [0.0, 0.0, 0.0]
            n[axis] = 1.0 if side else -1.0
            u, v = (axis + 1) % 3, (axis + 2) % 3
            base = len(pos)
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis] = hi[axis] if side else lo[axis]
                p[u] = hi[u] if a else lo[u]
                p[v] = hi[v] if b else lo[v]
                pos.append(tuple(p))
                nrm.append(tuple(n))
            # Counter-clockwise seen from outside.
            quad = [0, 1, 2, 0, 2, 3] if side else [0, 2, 1, 0, 3, 2]
            idx += [base + k for k in quad]
    return pos, nrm, idx

sp, sn, si = sphere(6, 12)
bp, bn, bi = box((2.0, 2.0, 2.0), (3.0, 3.5, 2.5))

def f32s(vs):
    return b"".join(struct.pack("<3f", *v) for v in vs)

def u16s(vs):
    b = struct.pack("<%dH" % len(vs), *vs)
    return b + b"\0" * (-len(b) % 4)

chunks = [f32s(sp), f32s(sn), u16s(si), f32s(bp), f32s(bn), u16s(bi)]
views, offset = [], 0
for c in chunks:
    views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(c)})
    offset += len(c)
for k in range(6):
    views[k]["target"] = 34963 if k in (2, 5) else 34962
views[2]["byteLength"] = 2 * len(si)
views[5]["byteLength"] = 2 * len(bi)
data = b"".join(chunks)

def acc(view, vs, typ="VEC3", ctype=5126, bounds=False):
    a = {"bufferView": view, "componentType": ctype, "count": len(vs), "type": typ}
    if bounds:
        a["min"] = [min(v[i] for v in vs) for i in range(3)]
        a["max"] = [max(v[i] for v in vs) for i in range(3)]
    return a

z = math.radians(30) / 2
doc = {
    "asset": {"version": "2.0", "generator": "make_source.py"},
    "scene": 0,
    "scenes": [{"nodes": [0]}],
    "nodes": [
        {"name": "rock", "translation": [0.5, -1.2, 0.3], "rotation": [0, 0, math.sin(z), math.cos(z)],
         "scale": [1.5, 1.5, 1.5], "mesh": 0, "children": [1]},
        {"name": "block", "translation": [0, 1.5, 0], "scale": [0.5, 0.25, 0.5], "mesh": 1},
    ],
    "meshes": [
        {"name": "sphere", "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "material": 0}]},
        {"name": "box", "primitives": [{"attributes": {"POSITION": 3, "NORMAL": 4}, "indices": 5, "material": 1}]},
    ],
    "materials": [
        {"name": "sand", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.7, 0.5, 1.0]}},
        {"name": "slate", "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.3, 0.4, 1.0]}},
    ],
    "accessors": [
        acc(0, sp, bounds=True), acc(1, sn), acc(2, si, "SCALAR", 5123),
        acc(3, bp, bounds=True), acc(4, bn), acc(5, bi, "SCALAR", 5123),
    ],
    "bufferViews": views,
    "buffers": [{"byteLength": len(data),
                 "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}],
}
with open("source.gltf", "w") as f:
    json.dump(doc, f, indent=1)

# instances.gltf: one box mesh (the block above, with its materials) under four nodes with
# different transforms, for the tools to turn into EXT_mesh_gpu_instancing.
def quat(axis, deg):
    h = math.radians(deg) / 2
    n = math.sqrt(sum(a * a for a in axis))
    return [a / n * math.sin(h) for a in axis] + [math.cos(h)]

box_data = b"".join(chunks[3:])
box_views = [dict(v, byteOffset=v["byteOffset"] - views[3]["byteOffset"]) for v in views[3:]]
instances = {
    "asset": {"version": "2.0", "generator": "make_source.py (instances)"},
    "scene": 0,
    "meshes": [{"name": "box", "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "material": 0}]}],
    "materials": [doc["materials"][1]],
    "accessors": [dict(a, bufferView=a["bufferView"] - 3) for a in doc["accessors"][3:]],
    "bufferViews": box_views,
    "buffers": [{"byteLength": len(box_data),
                 "uri": "data:application/octet-stream;base64," + base64.b64encode(box_data).decode()}],
}
instances["nodes"] = [
    {"name": "a", "mesh": 0},
    {"name": "b", "mesh": 0, "translation": [4, 0, 0], "rotation": quat([0, 1, 0], 90)},
    {"name": "c", "mesh": 0, "translation": [0, 1, -3], "rotation": quat([1, 1, 0], 35), "scale": [2, 2, 2]},
    {"name": "d", "mesh": 0, "translation": [-2, 0.5, 1], "scale": [0.5, 1.5, 1]},
]
instances["scenes"] = [{"nodes": [0, 1, 2, 3]}]
with open("instances.gltf", "w") as f:
    json.dump(instances, f, indent=1)
