#!/usr/bin/env bash
# The main job on bundled, generated data: install, build, render scenes with the simulator and run
# every tool on them, chained as shell pipelines; ends with a short summary. Outputs in out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
# BINOCLE_DEMO_BIN: run installed tools (e.g. /usr/bin from the .deb) instead of building.
if [ -z "${BINOCLE_DEMO_BIN:-}" ]; then
  ./scripts/setup.sh
  ./scripts/build.sh build >/dev/null
fi
bin=${BINOCLE_DEMO_BIN:-$PWD/build/bin}
out=${BINOCLE_DEMO_OUT:-$PWD/out/demo}
rm -rf "$out"
mkdir -p "$out"
log() { printf '\n== %s\n' "$*" >&2; }
# json FILE CODE: runs CODE with r = the list of records of a JSON Lines file (or [the object] of a JSON file).
json() {
  python3 -c "
import json,sys
text=open(sys.argv[1]).read()
try: r=[json.loads(text)]
except ValueError: r=[json.loads(l) for l in text.splitlines() if l.strip()]
$2" "$1"
}

log "1. Calibration: render 20 chessboard views, calibrate, report"
"$bin/binocle-synth" data/scenes/chessboard_stereo.yaml -o "$out/chessboard" >/dev/null
"$bin/binocle-calibrate" stereo --left "$out/chessboard/left" --right "$out/chessboard/right" \
  --pattern chessboard --cols 9 --rows 6 --square 25 -o "$out/calibrated_rig.yaml" \
  --report "$out/calibration_report.json" --coverage "$out/coverage.png" 2>"$out/calibrate.log"

log "2. Passive stereo: boxes scene -> rectify -> disparity -> measure -> avoid decide"
"$bin/binocle-synth" data/scenes/boxes.yaml -o "$out/boxes" --frames 1 >/dev/null
"$bin/binocle-rectify" --rig "$out/boxes/rig.yaml" "$out/boxes" -o "$out/boxes_rect" \
  | "$bin/binocle-disparity" - -o "$out/boxes_disp" --max-disp 256 --color "$out/boxes_disp" \
  | "$bin/binocle-measure" - --overlay "$out/boxes_overlay" --grid "$out/boxes_grid" \
  | tee "$out/boxes_obstacles.jsonl" \
  | "$bin/binocle-avoid" decide - > "$out/boxes_decisions.jsonl"

log "3. Laser scanner (seed 004): one camera, four lasers -> stripes -> distances and widths"
"$bin/binocle-synth" data/scenes/mono_laser.yaml -o "$out/mono_laser" --frames 1 >/dev/null
"$bin/binocle-stripes" "$out/mono_laser" \
  | "$bin/binocle-measure" - --rig "$out/mono_laser/rig.yaml" > "$out/mono_laser_obstacles.jsonl"

log "4. Depth model: seed 002's Table 3 pairs, cubic vs inverse model"
"$bin/binocle-fitdepth" data/seed002_table3.csv -o "$out/depth_model.yaml" --plot "$out/depth_fit.png" \
  > "$out/depth_fit.json"

log "5. Corridor heading from the vanishing point: a corridor rendered at yaw -20, 0, +20 deg"
"$bin/binocle-synth" data/scenes/corridor.yaml -o "$out/corridor" --frames 9 >/dev/null
"$bin/binocle-heading" "$out/corridor" --overlay "$out/heading" > "$out/heading.jsonl"

log "6. Live loop in closed loop with the simulator (seed 002 scenario: obstacle slightly right)"
"$bin/binocle-avoid" live --left sim:data/scenes/avoid_right_obstacle.yaml --max-frames 3 --dry-run > "$out/live.jsonl"

log "7. Moving target: KLT tracks fused with stereo depth"
"$bin/binocle-synth" data/scenes/moving_target.yaml -o "$out/moving" --frames 20 >/dev/null
"$bin/binocle-track" "$out/moving" --roi 270,190,100,100 -o "$out/tracks.jsonl" >/dev/null

log "Summary (outputs in $out)"
json "$out/calibration_report.json" "
c=r[0]; v=c['calibration_views']
print(f\"calibration: RMS {c['rms_px']:.3f} px, rectified epipolar {v['epipolar_rms_px']:.3f} px RMS, corner spacing {v['spacing_error_pct']:+.3f} % (true square 25 mm)\")"
json "$out/boxes_obstacles.jsonl" "
o=r[0]['obstacles']; print(f'boxes: {len(o)} obstacles, nearest', ', '.join(f\"{x['distance_mm']:.0f} mm\" for x in sorted(o,key=lambda x:x['distance_mm'])[:4]))"
json "$out/boxes_decisions.jsonl" "print('maneuver:', r[0]['action'], f\"{r[0]['turn_percent']:.0f} %\", '-', r[0]['reason'])"
json "$out/mono_laser_obstacles.jsonl" "
x=r[0]; print(f\"laser scanner: {len(x.get('points3d',[]))} 3D points,\", ', '.join(f\"obstacle at {o.get('distance_mm',0):.1f} mm, {o.get('width_mm',0):.1f} mm wide\" for o in x.get('obstacles',[])))"
json "$out/depth_fit.json" "
j=r[0]
for m in j.get('models',[]): print(f\"depth model {m.get('name')}: R2 {m.get('r2',float('nan')):.4f}, MAE {m.get('mae_mm',float('nan')):.1f} mm, LOO MAE {m['cv']['mae_mm']:.1f} mm\")"
json "$out/heading.jsonl" "
import math
truth={}
for l in open('$out/corridor/frames.jsonl'):
  f=json.loads(l); M=f['rig_pose_world']; truth[f['frame']]=math.degrees(math.atan2(-M[0][2], M[2][2]))
print('heading (estimate / truth):', ', '.join(f\"{x['heading']['heading_deg']:+.2f} / {truth.get(x['frame'],float('nan')):+.2f} deg\" for x in r[::4]))"
json "$out/live.jsonl" "print('live:', ', '.join(f\"{x['action']} {x.get('turn_percent',0):.0f} %\" for x in r if 'action' in x and 'event' not in x))"
json "$out/tracks.jsonl" "
t=[x for x in r if x.get('targets')]
print(f'tracking: {len(r)} frames, {len(t)} with a target' + (f\", last at {t[-1]['targets'][0]['position_mm']} mm\" if t else ''))"
