#!/usr/bin/env python3
"""Deterministic vertex-clustering decimation of the SJTU crown scans (plain Python 3, no deps).

Usage: python3 decimate.py SRC.obj DST.obj CELL_MM

Every vertex is put in the cubic grid cell of side CELL_MM that contains it; each occupied cell
becomes one vertex at the mean of its members (cells numbered in order of first appearance, so
the result depends only on the input file); triangles are remapped and those that collapse or
repeat are dropped. Coordinates are written with 4 decimals (0.1 micrometre).
"""
import sys
src, dst, cell = sys.argv[1], sys.argv[2], float(sys.argv[3])
verts, faces = [], []
for line in open(src):
    if line.startswith('v '):
        verts.append(tuple(float(t) for t in line.split()[1:4]))
    elif line.startswith('f '):
        faces.append(tuple(int(t.split('/')[0]) - 1 for t in line.split()[1:4]))
cell_of = {}
sums = []
remap = []
for v in verts:
    key = tuple(int((c // cell)) for c in v)
    idx = cell_of.get(key)
    if idx is None:
        idx = len(sums)
        cell_of[key] = idx
        sums.append([0.0, 0.0, 0.0, 0])
    s = sums[idx]
    s[0] += v[0]; s[1] += v[1]; s[2] += v[2]; s[3] += 1
    remap.append(idx)
seen = set()
out_faces = []
for f in faces:
    a, b, c = (remap[i] for i in f)
    if a == b or b == c or a == c:
        continue
    key = tuple(sorted((a, b, c)))
    if key in seen:
        continue
    seen.add(key)
    out_faces.append((a, b, c))
# drop vertices that no face uses, keeping order
used = sorted({i for f in out_faces for i in f})
new_id = {old: k for k, old in enumerate(used)}
with open(dst, 'w') as out:
    out.write('# %s decimated by vertex clustering, cell %.3f mm (decimate.py)\n' % (src.split('/')[-1], cell))
    for old in used:
        s = sums[old]
        out.write('v %.4f %.4f %.4f\n' % (s[0] / s[3], s[1] / s[3], s[2] / s[3]))
    for a, b, c in out_faces:
        out.write('f %d %d %d\n' % (new_id[a] + 1, new_id[b] + 1, new_id[c] + 1))
print(dst, len(used), 'vertices', len(out_faces), 'faces')
