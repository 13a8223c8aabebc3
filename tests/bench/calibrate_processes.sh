#!/usr/bin/env bash
# binocle-calibrate stereo beside OpenCV's stereo_calib.cpp sample as whole processes, on the 13
# opencv-doc chessboard pairs, interleaved N times (default 7): median CPU (user + sys) and wall time
# of each, and the ratios binocle / sample.
#   tests/bench/calibrate_processes.sh [BUILD_DIR] [N] [-- extra binocle-calibrate flags]
set -euo pipefail
build=${1:-build}
n=${2:-7}
shift $(( $# < 2 ? $# : 2 )) || true
[[ ${1:-} == -- ]] && shift
data=/usr/share/doc/opencv-doc/examples/data
sample=$build/bin/opencv_stereo_calib_sample
[[ -x $sample && -f $data/stereo_calib.xml ]] || { echo "needs opencv-doc and $sample" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/L" "$work/R" "$work/s"
# The sample reads an image list and writes its YAML files into the working directory: a list of
# absolute paths, run in the work directory.
printf '<?xml version="1.0"?>\n<opencv_storage>\n<imagelist>\n' >"$work/list.xml"
for i in 01 02 03 04 05 06 07 08 09 11 12 13 14; do
  ln -s "$data/left$i.jpg" "$work/L/$i.jpg"
  ln -s "$data/right$i.jpg" "$work/R/$i.jpg"
  printf '"%s"\n"%s"\n' "$data/left$i.jpg" "$data/right$i.jpg" >>"$work/list.xml"
done
printf '</imagelist>\n</opencv_storage>\n' >>"$work/list.xml"
measure() {  # DIR CMD...: "cpu wall" of one run of CMD in DIR
  local dir=$1 t
  shift
  t=$(cd "$dir" && /usr/bin/time -f "%U %S %e" -o /dev/stdout "$@" 2>/dev/null | tail -1)
  awk '{printf "%.3f %.3f\n", $1 + $2, $3}' <<<"$t"
}
sample=$(realpath "$sample")
binocle=$(realpath "$build/bin/binocle-calibrate")
for ((k = 0; k < n; ++k)); do
  measure "$work/s" "$sample" -w=9 -h=6 -s=1 -nr "$work/list.xml" >>"$work/sample.txt"
  measure "$work/s" "$binocle" stereo --left "$work/L" --right "$work/R" --cols 9 --rows 6 \
    --square 1 -o "$work/s/rig.yaml" --report "$work/s/report.json" "$@" >>"$work/binocle.txt"
done
median() { sort -n | awk '{a[NR] = $1} END {print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }
sc=$(cut -d' ' -f1 "$work/sample.txt" | median); sw=$(cut -d' ' -f2 "$work/sample.txt" | median)
bc=$(cut -d' ' -f1 "$work/binocle.txt" | median); bw=$(cut -d' ' -f2 "$work/binocle.txt" | median)
echo "opencv stereo_calib sample: cpu ${sc} s, wall ${sw} s (median of $n)"
echo "binocle-calibrate stereo:   cpu ${bc} s, wall ${bw} s (median of $n)"
awk -v a="$bc" -v b="$sc" -v c="$bw" -v d="$sw" 'BEGIN {printf "ratio binocle / sample: cpu %.2f, wall %.2f\n", a / b, c / d}'
