#!/usr/bin/env bash
# ctest: scripts/batch.sh over 20 small simulator datasets (320x240, 2 frames, one with a broken
# rig.yaml) with 2 job slots: killed (SIGKILL to the whole run) after a few datasets, resumed with
# --resume, every dataset's records equal those of a single run of the same chain by hand, the
# resumed run runs exactly the datasets the job log did not list, the broken one is reported
# (exit 4) without stopping the others, and no half-written output lies under a dataset's name.
# Usage: test_batch.sh REPO BIN
set -euo pipefail
repo=$1
bin=$2
py=/usr/bin/python3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "test_batch: FAIL: $*" >&2; exit 1; }

# A small scene: the boxes scene at half resolution.
sed -e 's/image_width: 640/image_width: 320/; s/image_height: 480/image_height: 240/' \
    -e 's/fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5/fx: 350.0, fy: 350.0, cx: 159.5, cy: 119.5/' \
    "$repo/data/scenes/boxes.yaml" > "$tmp/small.yaml"
grep -q 'image_width: 320' "$tmp/small.yaml" || fail "scene not shrunk"
datasets=()
for i in $(seq -w 1 20); do
  "$bin/binocle-synth" "$tmp/small.yaml" -o "$tmp/data/set_$i" --seed "$((10#$i))" --frames 2 --supersample 1 >/dev/null 2>&1
  datasets+=("$tmp/data/set_$i")
done
echo "garbage: [" > "$tmp/data/set_07/rig.yaml"  # the broken one

# 20 single runs of the demo's chain, by hand.
for d in "${datasets[@]}"; do
  n=$(basename "$d")
  mkdir -p "$tmp/single/$n"
  (cd "$tmp/single/$n" && set +e +o pipefail &&
    "$bin/binocle-rectify" --rig "$d/rig.yaml" "$d" -o rect 2>/dev/null | "$bin/binocle-disparity" - -o disp --max-disp 256 2>/dev/null |
    "$bin/binocle-measure" - 2>/dev/null | "$bin/binocle-avoid" decide - > records.jsonl 2>/dev/null) || true
done

# The batch, killed once a few datasets are done.
out=$tmp/out
setsid "$repo/scripts/batch.sh" -o "$out" --jobs 2 --bin "$bin" "${datasets[@]}" > "$tmp/run1.jsonl" 2> "$tmp/run1.err" &
pid=$!
for _ in $(seq 1 1200); do
  [[ -f $out/joblog ]] && [[ $(($(wc -l < "$out/joblog") - 1)) -ge 5 ]] && break
  sleep 0.1
done
kill -KILL -- "-$pid" 2>/dev/null || fail "the batch ended before it could be killed"
wait "$pid" 2>/dev/null || true
done_before=$(tail -n +2 "$out/joblog" | grep -o 'set_[0-9][0-9]' | sort -u)
n_before=$(echo "$done_before" | grep -c . || true)
[[ $n_before -ge 5 && $n_before -lt 20 ]] || fail "killed after $n_before datasets"
# Atomic outputs: whatever lies under a dataset's name is complete.
for d in "$out"/set_*; do
  [[ -e $d ]] || continue
  [[ -f $d/summary.json && -f $d/records.jsonl ]] || fail "incomplete output $d"
done

# Resumed: only the datasets the job log does not list.
code=0
"$repo/scripts/batch.sh" -o "$out" --jobs 2 --bin "$bin" --resume "${datasets[@]}" > "$tmp/run2.jsonl" 2> "$tmp/run2.err" || code=$?
[[ $code -eq 4 ]] || { cat "$tmp/run2.err" >&2; fail "resumed run exit $code, expected 4 (one broken dataset)"; }
ran=$("$py" -c 'import json,sys; print("\n".join(sorted(json.loads(l)["name"] for l in open(sys.argv[1]) if l.strip())))' "$tmp/run2.jsonl")
expected=$(for d in "${datasets[@]}"; do basename "$d"; done | grep -vxF -f <(echo "$done_before") || true)
[[ $ran == "$expected" ]] || fail "resumed run ran [$(echo $ran)], expected [$(echo $expected)]"
grep -q '^20 datasets: 19 ok, 1 failed' "$tmp/run2.err" || { cat "$tmp/run2.err" >&2; fail "final table"; }
grep -q '^set_07 .*failed .*binocle-rectify: error: .*set_07/rig.yaml' "$tmp/run2.err" || { cat "$tmp/run2.err" >&2; fail "broken dataset not reported"; }
ls -a "$out" | grep -q '\.tmp\.' && fail "temporary directories left: $(ls -a "$out")"

# Every dataset's records as the single run's (meta: argv and time differ); summaries complete.
"$py" - "$tmp/single" "$out" <<'EOF' || fail "records differ"
import json, os, sys
single, out = sys.argv[1:]
def records(p):
    rs = [json.loads(l) for l in open(p) if l.strip()]
    for r in rs: r.pop("meta", None)
    return rs
for i in range(1, 21):
    n = "set_%02d" % i
    broken = n == "set_07"
    d = os.path.join(out, ".failed" if broken else "", n)
    s = json.load(open(os.path.join(d, "summary.json")))
    assert s["name"] == n and s["status"] == ("failed" if broken else "ok"), s
    assert (s["exit_code"] == 3) if broken else (s["exit_code"] == 0 and s["error"] is None), s
    assert s["output"] == (None if broken else d), s
    assert set(s) >= {"dataset", "status", "exit_code", "frames", "seconds", "output", "error"}, s
    a, b = records(os.path.join(single, n, "records.jsonl")), records(os.path.join(d, "records.jsonl"))
    assert a == b, n
    assert s["frames"] == len(a) == (0 if broken else 2), (n, s["frames"], len(a))
print("records identical for 20 datasets")
EOF

# Resumed again: nothing to run, the same table and exit code.
code=0
"$repo/scripts/batch.sh" -o "$out" --jobs 2 --bin "$bin" --resume "${datasets[@]}" > "$tmp/run3.jsonl" 2> "$tmp/run3.err" || code=$?
[[ $code -eq 4 && ! -s $tmp/run3.jsonl ]] || fail "second resume ran something or exit $code"
grep -q '^20 datasets: 19 ok, 1 failed' "$tmp/run3.err" || fail "second resume table"
# --table: runs nothing, the same table.
code=0
"$repo/scripts/batch.sh" -o "$out" --table "${datasets[@]}" > "$tmp/run4.jsonl" 2> "$tmp/run4.err" || code=$?
[[ $code -eq 4 && ! -s $tmp/run4.jsonl ]] || fail "--table ran something or exit $code"
grep -q '^20 datasets: 19 ok, 1 failed' "$tmp/run4.err" || fail "--table table"
# Usage errors: exit 2.
code=0; "$repo/scripts/batch.sh" "${datasets[0]}" 2>/dev/null || code=$?
[[ $code -eq 2 ]] || fail "missing -o: exit $code"
code=0; "$repo/scripts/batch.sh" -o "$out" "${datasets[0]}" "$tmp/single/set_01" 2>/dev/null || code=$?
[[ $code -eq 2 ]] || fail "duplicate names: exit $code"
echo "test_batch: ok (killed after $n_before of 20, resumed the other $((20 - n_before)))"
