#!/usr/bin/env bash
# The README's figure, docs/results.png, from the committed results (never drawn by hand):
# Oxford-affine MMA@3 per group at 1000 keypoints, and ETH-protocol sparse points per scene
# at 2048 (median over the seeds' largest models), HDD-Net's default beside COLMAP SIFT
# (cut to 2048 on ETH). Needs python3 (its json module) and gnuplot.
#   scripts/plot_results.sh [output.png]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-docs/results.png}"
OXFORD=eval/results/oxford-affine-2026-12-22-signal/results.json
ETH=pipelines/results/eth_strecha_signal_2026-12-22.json
TEMPLE_HDD=pipelines/results/eth_templering_2026-12-22.json         # the default (reference 2400)
TEMPLE_SIFT=pipelines/results/eth_templering_ref1600_2026-12-22.json  # its SIFT cut row
command -v gnuplot > /dev/null || { echo "ERROR: gnuplot not found (Debian package gnuplot-nox)" >&2; exit 1; }
TMP="$(mktemp -d)"; trap 'rm -rf "$TMP"' EXIT
python3 - "$OXFORD" "$ETH" "$TEMPLE_HDD" "$TEMPLE_SIFT" "$TMP" <<'PY'
import json, statistics, sys
oxford, eth, temple_hdd, temple_sift, tmp = sys.argv[1:]
runs = {(r["method"], r["budget"]): r for r in json.load(open(oxford))["runs"]}
with open(tmp + "/oxford.dat", "w") as f:
    for g_h, g_s in zip(runs[("hddnet", 1000)]["groups"], runs[("colmap_sift", 1000)]["groups"]):
        f.write('"%s" %.4f %.4f\n' % (g_h["group"], g_h["mma"][2], g_s["mma"][2]))  # MMA@3
def points(entry):
    seeds = entry.get("mapper_seeds") or [{"model": entry["model"]}]
    return statistics.median(s["model"]["statistics"]["points"] for s in seeds)
rows = {}
for path in (eth, temple_hdd, temple_sift):
    for e in json.load(open(path)):
        if e["method"] in ("hddnet", "sift_cut") and e["status"] == "ok":
            rows.setdefault(e["scene"], {}).setdefault(e["method"], points(e))
with open(tmp + "/eth.dat", "w") as f:
    for scene in ("fountain-P11", "Herz-Jesus-P8", "templeRing"):
        f.write('"%s" %g %g\n' % (scene, rows[scene]["hddnet"], rows[scene]["sift_cut"]))
PY
gnuplot <<GP
set terminal pngcairo size 1200,420 font ",11" noenhanced
set output "$OUT"
set multiplot layout 1,2
set style data histograms
set style histogram clustered gap 1
set style fill solid 0.85 border -1
set boxwidth 0.9
set key top left
set xtics font ",10"
set grid ytics
set title "Oxford-affine, 1000 keypoints: MMA@3"
set yrange [0:1]
plot "$TMP/oxford.dat" using 2:xtic(1) title "HDD-Net (default)" lc rgb "#1f77b4", \
     "" using 3 title "COLMAP SIFT" lc rgb "#ff7f0e"
set title "ETH protocol, 2048 keypoints: sparse points (median over seeds)"
set yrange [0:*]
plot "$TMP/eth.dat" using 2:xtic(1) title "HDD-Net (default)" lc rgb "#1f77b4", \
     "" using 3 title "COLMAP SIFT cut to 2048" lc rgb "#ff7f0e"
unset multiplot
GP
echo "wrote $OUT"
