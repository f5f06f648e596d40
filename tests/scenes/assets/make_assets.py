#!/usr/bin/env python3
"""Writes the small glTF test assets next to this script.

two_nodes.gltf (embedded base64 buffer), two_nodes.glb (binary) and external.gltf +
external.bin (external buffer) hold the same content: a parent node (translation [1,0,0],
90 degrees about +Y) with a green indexed quad without normals, its child (translation
[0,0,2], scale 2) with a red triangle with normals, and a second root with a POINTS
primitive that loaders must skip. no_triangles.gltf holds only the points; broken.gltf is
truncated JSON. Run: python3 make_assets.py
"""
import base64, json, math, struct

tri_pos = [(0, 0, 0), (1, 0, 0), (0, 0, -1)]
tri_nrm = [(0, 1, 0)] * 3
quad_pos = [(-0.5, 0, -0.5), (0.5, 0, -0.5), (0.5, 0, 0.5), (-0.5, 0, 0.5)]
quad_idx = [0, 3, 2, 0, 2, 1]
pt_pos = [(0, 5, 0)]

def f32s(vs):
    return b"".join(struct.pack("<3f", *v) for v in vs)

chunks = [f32s(tri_pos), f32s(tri_nrm), f32s(quad_pos), struct.pack("<6H", *quad_idx), f32s(pt_pos)]
views, offset = [], 0
for c in chunks:
    views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(c)})
    offset += len(c)
data = b"".join(chunks)

def acc(view, count, typ, ctype=5126, vs=None):
    a = {"bufferView": view, "componentType": ctype, "count": count, "type": typ}
    if vs is not None:
        a["min"] = [min(v[i] for v in vs) for i in range(3)]
        a["max"] = [max(v[i] for v in vs) for i in range(3)]
    return a

s = math.sin(math.pi / 4)
def doc(buffer, meshes, nodes, scene_nodes):
    return {
        "asset": {"version": "2.0", "generator": "make_assets.py"},
        "scene": 0,
        "scenes": [{"nodes": scene_nodes}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [
            {"name": "red", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.1, 0.1, 1.0]}},
            {"name": "green", "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.7, 0.2, 1.0]}},
        ],
        "accessors": [
            acc(0, 3, "VEC3", vs=tri_pos), acc(1, 3, "VEC3"), acc(2, 4, "VEC3", vs=quad_pos),
            acc(3, 6, "SCALAR", 5123), acc(4, 1, "VEC3", vs=pt_pos),
        ],
        "bufferViews": views,
        "buffers": [buffer],
    }

meshes = [
    {"name": "triangle", "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "material": 0}]},
    {"name": "quad", "primitives": [{"attributes": {"POSITION": 2}, "indices": 3, "material": 1}]},
    {"name": "points", "primitives": [{"attributes": {"POSITION": 4}, "mode": 0}]},
]
nodes = [
    {"name": "parent", "translation": [1, 0, 0], "rotation": [0, s, 0, s], "mesh": 1, "children": [1]},
    {"name": "child", "translation": [0, 0, 2], "scale": [2, 2, 2], "mesh": 0},
    {"name": "points", "mesh": 2},
]

embedded = {"byteLength": len(data), "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}
with open("two_nodes.gltf", "w") as f:
    json.dump(doc(embedded, meshes, nodes, [0, 2]), f, indent=1)
with open("external.gltf", "w") as f:
    json.dump(doc({"byteLength": len(data), "uri": "external.bin"}, meshes, nodes, [0, 2]), f, indent=1)
with open("external.bin", "wb") as f:
    f.write(data)

j = json.dumps(doc({"byteLength": len(data)}, meshes, nodes, [0, 2])).encode()
j += b" " * (-len(j) % 4)
binchunk = data + b"\0" * (-len(data) % 4)
glb = struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(j) + 8 + len(binchunk))
glb += struct.pack("<I4s", len(j), b"JSON") + j + struct.pack("<I4s", len(binchunk), b"BIN\0") + binchunk
with open("two_nodes.glb", "wb") as f:
    f.write(glb)

points_only = doc(embedded, [meshes[2]], [{"name": "points", "mesh": 0}], [0])
with open("no_triangles.gltf", "w") as f:
    json.dump(points_only, f, indent=1)
with open("broken.gltf", "w") as f:
    f.write('{"asset": {"version": "2.0"}, "meshes": [\n')
