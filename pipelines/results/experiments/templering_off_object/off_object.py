#!/usr/bin/env python3
"""off_object.py centres PAR: 'name X Y Z' camera centres (C = -R^T t) of a Middlebury par file.
off_object.py count MODEL_TXT_DIR DATABASE: points and observations off templeRing's box."""
import collections, math, sqlite3, struct, sys

# templeRing's tight bounding box (its README).
LO, HI = [-0.023121, -0.038009, -0.091940], [0.078626, 0.121636, -0.017395]


def off(x):
    return math.sqrt(sum(max(LO[i] - x[i], 0, x[i] - HI[i]) ** 2 for i in range(3))) > 0.01


if sys.argv[1] == "centres":
    for line in open(sys.argv[2]).read().split("\n")[1:]:
        p = line.split()
        if not p:
            continue
        v = [float(a) for a in p[1:]]
        r, t = v[9:18], v[18:21]
        print(p[0], *("%.9f" % -(r[i] * t[0] + r[3 + i] * t[1] + r[6 + i] * t[2]) for i in range(3)))
    sys.exit(0)

model, db = sys.argv[2], sys.argv[3]
con = sqlite3.connect(db)
names = {i: n for i, n in con.execute("select image_id, name from images")}
kp = {names[i]: (c, d) for i, r, c, d in con.execute("select image_id, rows, cols, data from keypoints")}
lines = [l for l in open(model + "/images.txt") if not l.startswith("#")]
img = {int(lines[i].split()[0]): lines[i].split()[9] for i in range(0, len(lines), 2)}
n = n_off = 0
by_scale = collections.defaultdict(lambda: [0, 0])
for line in open(model + "/points3D.txt"):
    if line.startswith("#"):
        continue
    p = line.split()
    o = off([float(a) for a in p[1:4]])
    n += 1
    n_off += o
    tr = p[8:]
    for j in range(0, len(tr), 2):
        cols, data = kp[img[int(tr[j])]]
        k = struct.unpack_from("%df" % cols, data, int(tr[j + 1]) * cols * 4)
        # 4 columns: x, y, scale, orientation; 6 (COLMAP's SIFT): x, y and the affine shape.
        s = k[2] if cols == 4 else math.sqrt(abs(k[2] * k[5] - k[3] * k[4]))
        b = by_scale[round(2 * math.log2(max(s, 1e-3))) / 2]
        b[0] += 1
        b[1] += o
print("points %d, more than 1 cm off the temple %d (%.1f %%)" % (n, n_off, 100.0 * n_off / max(n, 1)))
for s in sorted(by_scale):
    t, o = by_scale[s]
    print("  observations at log2(scale) %4.1f: %6d, of off-temple points %5d (%.1f %%)" % (s, t, o, 100.0 * o / t))
