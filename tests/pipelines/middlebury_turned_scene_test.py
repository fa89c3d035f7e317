#!/usr/bin/env python3
"""pipelines/middlebury_turned_scene.py on a two-view scene: the view with positive latitude
gets a camera under which every point projects turned by 180 degrees, the other stays as it
was, the images are linked, and bad input fails naming the file.
  middlebury_turned_scene_test.py <source dir> <scratch dir>"""
import os
import shutil
import struct
import subprocess
import sys
import zlib

src, tmp = sys.argv[1], sys.argv[2]
script = os.path.join(src, "pipelines", "middlebury_turned_scene.py")
shutil.rmtree(tmp, ignore_errors=True)
scene = os.path.join(tmp, "scene")
os.makedirs(scene)
W, H = 64, 48


def write_png(path):
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    raw = b"".join(b"\x00" + bytes(W) for _ in range(H))
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", W, H, 8, 0, 0, 0, 0))
                + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


K = [50.0, 0.0, 30.2, 0.0, 51.0, 20.7, 0.0, 0.0, 1.0]
R = [0.36, 0.48, -0.8, -0.8, 0.6, 0.0, 0.48, 0.64, 0.6]  # a rotation
t = [0.1, -0.2, 2.0]
for n in ("v1.png", "v2.png"):
    write_png(os.path.join(scene, n))
with open(os.path.join(scene, "s_par.txt"), "w") as f:
    f.write("2\n")
    for n in ("v1.png", "v2.png"):
        f.write(n + " " + " ".join(str(x) for x in K + R + t) + "\n")
with open(os.path.join(scene, "s_ang.txt"), "w") as f:
    f.write("-30.0 10.0 v1.png\n30.0 190.0 v2.png\n")


def run(*args):
    return subprocess.run([sys.executable, script] + list(args), capture_output=True, text=True)


def cameras(path):
    cams = {}
    for line in open(path).read().split("\n")[1:]:
        p = line.split()
        if p:
            cams[p[0]] = [float(x) for x in p[1:]]
    return cams


def project(v, X):
    k, r, tt = v[0:9], v[9:18], v[18:21]
    c = [sum(r[3 * i + j] * X[j] for j in range(3)) + tt[i] for i in range(3)]
    x = [sum(k[3 * i + j] * c[j] for j in range(3)) for i in range(3)]
    return x[0] / x[2], x[1] / x[2]


def check(cond, msg):
    if not cond:
        sys.exit("FAILED: " + msg)


out = os.path.join(tmp, "turned")
r = run(scene, out)
check(r.returncode == 0, "the script failed: " + r.stderr)
check("1 of 2 cameras turned (v2.png)" in r.stdout, "unexpected report: " + r.stdout)
cams, before = cameras(os.path.join(out, "s_par.txt")), cameras(os.path.join(scene, "s_par.txt"))
check(cams["v1.png"] == before["v1.png"], "the view with negative latitude changed")
for X in ([0.0, 0.0, 0.0], [0.3, -0.2, 0.5], [-0.4, 0.1, -0.3]):
    u, v = project(before["v2.png"], X)
    u2, v2 = project(cams["v2.png"], X)
    check(abs(u2 - (W - 1 - u)) < 1e-9 and abs(v2 - (H - 1 - v)) < 1e-9,
          "point %s: (%f, %f) turned should be (%f, %f), got (%f, %f)" % (X, u, v, W - 1 - u, H - 1 - v, u2, v2))
check(os.path.islink(os.path.join(out, "v1.png")) and os.path.samefile(os.path.join(out, "v1.png"), os.path.join(scene, "v1.png")),
      "the images are not linked")
# Run again over the same output: the links are replaced, the result the same.
check(run(scene, out).returncode == 0 and cameras(os.path.join(out, "s_par.txt")) == cams, "a second run differs")
# --views names views; an unknown one fails naming the file.
r = run(scene, os.path.join(tmp, "none"), "--views", "v9.png")
check(r.returncode != 0 and "s_par.txt" in r.stderr and "v9.png" in r.stderr, "unknown view: " + r.stderr)
os.remove(os.path.join(scene, "s_ang.txt"))
r = run(scene, os.path.join(tmp, "noang"))
check(r.returncode != 0 and "_ang.txt" in r.stderr, "missing *_ang.txt: " + r.stderr)
print("ok")
