set terminal pngcairo noenhanced size 1440,460
set output 'curves.png'
set datafile separator ','
set multiplot layout 1,3
set xlabel 'step'
set grid
set key top right
a = 0.05
ema(x) = (ema_v = (ema_v != ema_v) ? x : a * x + (1 - a) * ema_v, ema_v)
set title 'detector loss (w_msip M-SIP + beta MS-Trip)'
ema_v = NaN
plot 'log.csv' using 1:6 with lines lc rgb '#b0c4de' title 'per step', '' using 1:(ema($6)) with lines lw 2 lc rgb '#1f3f8f' title 'moving average'
set title 'descriptor loss (HardNet)'
ema_v = NaN
plot 'log.csv' using 1:7 with lines lc rgb '#f4c2a1' title 'per step', '' using 1:(ema($7)) with lines lw 2 lc rgb '#a03010' title 'moving average'
set title 'validation'
set yrange [0:1]
set key bottom right
plot 'validation.csv' using 1:5 with linespoints title 'repeatability@3px', '' using 1:3 with linespoints title 'MMA@3px', '' using 1:4 with linespoints title 'MMA@5px'
unset multiplot
