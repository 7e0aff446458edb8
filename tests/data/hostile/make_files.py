#!/usr/bin/env python3
"""make_files.py: writes the hostile scenes of this folder (README.md) from the
project's own scenes: each a copy with one value moved where the renderer
cannot follow. Run from anywhere; rewrites the files in place."""
import json, struct, os, shutil
out = os.path.dirname(os.path.abspath(__file__))
root = os.path.join(out, '..', '..', '..')
src = os.path.join(root, 'scenes/cornell-box-emissive-gltf/CornellBox.glb')
d = bytes(open(src,'rb').read())
jl, = struct.unpack_from('<I', d, 12)
js = json.loads(d[20:20+jl]); bin_chunk = d[20+jl:]
bin_off = 20 + jl + 8
def pack(j):
    t = json.dumps(j, separators=(',', ':')).encode()
    t += b' ' * ((4 - len(t) % 4) % 4)
    body = struct.pack('<II', len(t), 0x4E4F534A) + t + bin_chunk
    return struct.pack('<III', 0x46546C67, 2, 12 + len(body)) + body
prim = js['meshes'][0]['primitives'][0]
a = js['accessors'][prim['attributes']['POSITION']]; bv = js['bufferViews'][a['bufferView']]
off = bin_off + bv.get('byteOffset', 0) + a.get('byteOffset', 0); stride = bv.get('byteStride', 12)
def poke(value, vertex, comp):
    b = bytearray(d); struct.pack_into('<f', b, off + vertex * stride + 4 * comp, value); return b
open(out + '/vertex-2e18.glb', 'wb').write(poke(-2e18, 2, 2))
open(out + '/vertex-5e26.glb', 'wb').write(poke(5e26, 1, 0))
j = json.loads(json.dumps(js)); j['nodes'][1]['scale'] = [1e19, 1e19, 1e19]
open(out + '/node-scale-1e19.glb', 'wb').write(pack(j))
j = json.loads(json.dumps(js)); j['cameras'] = [{'type': 'perspective', 'perspective': {'yfov': 0.7, 'znear': 0.1}}]
j['nodes'].append({'camera': 0, 'translation': [3e18, 0, 0]}); j['scenes'][j.get('scene', 0)]['nodes'].append(len(j['nodes']) - 1)
open(out + '/camera-3e18.glb', 'wb').write(pack(j))
j = json.loads(json.dumps(js)); j.setdefault('extensionsUsed', []).append('KHR_lights_punctual')
j.setdefault('extensions', {})['KHR_lights_punctual'] = {'lights': [{'type': 'point', 'intensity': 100}]}
j['nodes'].append({'extensions': {'KHR_lights_punctual': {'light': 0}}, 'translation': [0, -4e18, 0]}); j['scenes'][j.get('scene', 0)]['nodes'].append(len(j['nodes']) - 1)
open(out + '/light-4e18.glb', 'wb').write(pack(j))
# OBJ: the original Cornell box with one vertex at 2e18
os.makedirs(out + '/obj-vertex-2e18', exist_ok=True)
lines = open(os.path.join(root, 'scenes/cornell-original/CornellBox-Original.obj')).read().split('\n')
k = next(i for i, l in enumerate(lines) if l.startswith('v ')); lines[k] = 'v 2e18 0 0'
open(out + '/obj-vertex-2e18/CornellBox-Original.obj', 'w').write('\n'.join(lines))
shutil.copy(os.path.join(root, 'scenes/cornell-original/CornellBox-Original.mtl'), out + '/obj-vertex-2e18/')
