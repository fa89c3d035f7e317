# Experiment (issue 28): drop a text model's observations whose keypoint scale exceeds S
# (the coarse pyramid levels), then keep points with at least 2 observations.
import sqlite3, struct, sys
db_path, in_dir, out_dir, max_scale = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
db = sqlite3.connect(db_path)
names = {n: i for i, n in db.execute('select image_id, name from images')}
scales = {}
for iid, rows, cols, data in db.execute('select image_id, rows, cols, data from keypoints'):
    fl = struct.unpack('%df' % (rows * cols), data)
    scales[iid] = [fl[r * cols + 2] for r in range(rows)]
lines = open(in_dir + '/images.txt').read().split('\n')
header = [l for l in lines if l.startswith('#')]
body = [l for l in lines if l and not l.startswith('#')]
out_images, dropped = [], set()
image_points = {}
for k in range(0, len(body), 2):
    head, pts = body[k], body[k + 1].split()
    f = head.split(); iid_model = int(f[0]); name = f[9]
    dbid = names[name]
    new = []
    for j in range(0, len(pts), 3):
        x, y, pid = pts[j], pts[j + 1], int(pts[j + 2])
        idx = j // 3
        if pid != -1 and scales[dbid][idx] > max_scale:
            dropped.add((iid_model, idx)); pid = -1
        new += [x, y, str(pid)]
    out_images += [head, ' '.join(new)]
plines = open(in_dir + '/points3D.txt').read().split('\n')
out_points, kept_pts, removed_pts, kept_obs = [], 0, set(), 0
for l in plines:
    if not l or l.startswith('#'): continue
    f = l.split(); track = f[8:]
    nt = []
    for j in range(0, len(track), 2):
        if (int(track[j]), int(track[j + 1])) not in dropped: nt += track[j:j + 2]
    if len(nt) >= 4:
        out_points.append(' '.join(f[:8] + nt)); kept_pts += 1; kept_obs += len(nt) // 2
    else:
        removed_pts.add(f[0])
# Points removed: their remaining observations become -1 too.
final_images = []
for k in range(0, len(out_images), 2):
    pts = out_images[k + 1].split()
    for j in range(2, len(pts), 3):
        if pts[j] in removed_pts: pts[j] = '-1'
    final_images += [out_images[k], ' '.join(pts)]
import os, shutil
os.makedirs(out_dir, exist_ok=True)
shutil.copy(in_dir + '/cameras.txt', out_dir + '/cameras.txt')
open(out_dir + '/images.txt', 'w').write('\n'.join(header + final_images) + '\n')
open(out_dir + '/points3D.txt', 'w').write('\n'.join(out_points) + '\n')
print(f'dropped {len(dropped)} observations; kept {kept_pts} points, {kept_obs} observations; removed {len(removed_pts)} points')
