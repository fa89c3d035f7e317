#!/usr/bin/env python3
"""A Middlebury multi-view scene whose upside-down views' cameras are turned to match.

Middlebury's README: (lat, lon) and (-lat, 180 + lon) give the same view turned by 180
degrees in the image plane, so the views with positive latitude come upside down. Copies
of templeRing that stand every image upright (../shared/data/templeRing) kept those views'
cameras: the ground truth of 0032-0047 then projects the scene turned. ComputePoseErrors
compares such cameras turned, but a run with the ground truth's intrinsics
(eth_benchmark.sh --intrinsics ground_truth) needs the right principal point.

This writes OUTPUT/: links to the scene's files, and a <name>_par.txt in which each listed
view's camera is turned by 180 degrees about its optical axis: the first two rows of R and
t negated, the principal point mirrored to (W - 1 - cx, H - 1 - cy) (Middlebury's origin
is the first pixel's centre). A point that projected to (u, v) then projects to
(W - 1 - u, H - 1 - v).

Usage: middlebury_turned_scene.py SCENE OUTPUT [--views positive_latitude|NAME,NAME,...]
  SCENE: a folder with *_par.txt (and *_ang.txt for positive_latitude, the default).
  --views: which views to turn (default: those with positive latitude in *_ang.txt).
"""
import argparse
import glob
import os
import struct
import sys


def fail(msg):
    sys.exit("ERROR: " + msg)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    if head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        fail("%s: not a PNG image (Middlebury's are; the size is read from the header)" % path)
    return struct.unpack(">II", head[16:24])


def one(scene, pattern):
    found = glob.glob(os.path.join(scene, pattern))
    if len(found) != 1:
        fail("%s: expected one %s, found %d" % (scene, pattern, len(found)))
    return found[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("output")
    ap.add_argument("--views", default="positive_latitude")
    a = ap.parse_args()
    scene = os.path.abspath(a.scene)
    par_path = one(scene, "*_par.txt")
    if a.views == "positive_latitude":
        turn = set()
        ang_path = one(scene, "*_ang.txt")
        for n, line in enumerate(open(ang_path), 1):
            p = line.split()
            if not p:
                continue
            if len(p) != 3:
                fail("%s:%d: expected 'lat lon name'" % (ang_path, n))
            if float(p[0]) > 0:
                turn.add(p[2])
    else:
        turn = set(v for v in a.views.split(",") if v)

    lines = open(par_path).read().split("\n")
    out, seen = [lines[0]], set()
    for n, line in enumerate(lines[1:], 2):
        p = line.split()
        if not p:
            continue
        if len(p) != 22:
            fail("%s:%d: expected a name and 21 numbers" % (par_path, n))
        name, v = p[0], [float(x) for x in p[1:]]
        if name in turn:
            w, h = png_size(os.path.join(scene, name))
            v[2], v[5] = (w - 1) - v[2], (h - 1) - v[5]  # K: cx, cy
            for i in range(9, 15):  # R's first two rows
                v[i] = -v[i]
            v[18], v[19] = -v[18], -v[19]  # t's first two
            seen.add(name)
        out.append(name + " " + " ".join(repr(x) for x in v))
    missing = sorted(turn - seen)
    if missing:
        fail("views to turn not in %s: %s" % (par_path, ", ".join(missing)))

    os.makedirs(a.output, exist_ok=True)
    for f in sorted(os.listdir(scene)):
        dst = os.path.join(a.output, f)
        if f == os.path.basename(par_path):
            continue
        if os.path.lexists(dst):
            os.remove(dst)
        os.symlink(os.path.join(scene, f), dst)
    with open(os.path.join(a.output, os.path.basename(par_path)), "w") as f:
        f.write("\n".join(out) + "\n")
    print("%s: %d of %d cameras turned (%s)" % (a.output, len(seen), len(out) - 1,
                                              ", ".join(sorted(seen)) or "none"))


if __name__ == "__main__":
    main()
