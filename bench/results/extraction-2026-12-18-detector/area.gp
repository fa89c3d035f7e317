# gnuplot bench/results/extraction-2026-12-18-detector/area.gp (from the repository root)
set terminal pngcairo size 1100,420 font ",10"
set output "bench/results/extraction-2026-12-18-detector/area.png"
set multiplot layout 1,2 title "Extraction vs image area, 2 threads, 2048 keypoints, whole process (2026-12-18, detector kernels, quiet)"
set xlabel "image area (megapixels)"
set key top left
set grid
f = "bench/results/extraction-2026-12-18-detector/area.dat"
set ylabel "seconds per image"
plot f u 1:2 w lp t "COLMAP SIFT (CPU)", f u 1:3 w lp t "HDD-Net default", f u 1:4 w lp t "HDD-Net fast"
set ylabel "peak RSS (MiB)"
plot f u 1:5 w lp t "COLMAP SIFT (CPU)", f u 1:6 w lp t "HDD-Net default", f u 1:7 w lp t "HDD-Net fast"
unset multiplot
