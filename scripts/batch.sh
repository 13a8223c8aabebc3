#!/usr/bin/env bash
# Runs a pipeline over many dataset directories with GNU parallel: local job slots or several
# machines (--sshlogin/--slf), resumable (--joblog FILE --resume), each dataset's outputs written
# under a temporary directory and renamed into place when the pipeline succeeded. One JSON line per
# dataset on stdout, a table on stderr. docs/formats.md#scriptsbatchsh.
set -euo pipefail

self=$(readlink -f "$0")
repo=$(dirname "$(dirname "$self")")
py=/usr/bin/python3
[[ -x $py ]] || py=python3

# The demo's passive-stereo chain (scripts/demo.sh, step 2); run in the dataset's output directory.
default_pipeline='"$BIN/binocle-rectify" --rig "$DATASET/rig.yaml" "$DATASET" -o rect | "$BIN/binocle-disparity" - -o disp --max-disp 256 | "$BIN/binocle-measure" - | "$BIN/binocle-avoid" decide -'

usage() {
  cat <<'EOF'
Usage: scripts/batch.sh -o OUTDIR [options] DATASET...
       scripts/batch.sh -o OUTDIR [options] --datasets LIST   (one dataset directory per line)

Runs PIPELINE once per dataset directory with GNU parallel. Each dataset's outputs land in
OUTDIR/NAME/ (NAME = the dataset directory's name): built in OUTDIR/.NAME.tmp.PID/ and renamed
into place when the pipeline succeeds; a failed run is moved to OUTDIR/.failed/NAME/ (the last good
OUTDIR/NAME/ stays). The pipeline runs under bash -o pipefail in that directory with DATASET
(absolute path), NAME and BIN (the binocle tools) set; its stdout becomes records.jsonl, its
stderr stderr.log, and summary.json describes the run.

Options:
  -o, --out DIR        output root (required; on a shared filesystem with --sshlogin/--slf)
  --pipeline CMD       the command template (default: rectify | disparity | measure | avoid decide)
  --bin DIR            binocle tools (default: build/bin of this repository, else PATH)
  --jobs N             job slots per machine (parallel's -j; default: one per core)
  --sshlogin S         run on these machines (parallel's --sshlogin, repeatable; ':' = this one)
  --slf FILE           machines from a file (parallel's --sshloginfile)
  --joblog FILE        parallel's job log (default: OUTDIR/joblog)
  --resume             skip the datasets the job log lists as run (parallel's --resume)
  --datasets FILE      dataset directories, one per line ('-' = stdin)
  --table              run nothing: only the table of the datasets' last results (e.g. of a Slurm array)
  -h, --help           this help
  --worker OUTDIR BIN PIPELINE DATASET   one dataset, as parallel (or a Slurm array task) runs it

stdout: one JSON line per dataset run (dataset, name, status, exit_code, frames, seconds, output,
error, host). stderr: a table over all the datasets given (also those a resumed run skipped).
Exit codes: 0 every dataset ok; 2 usage; 4 a dataset failed or has no result (e.g. killed).
EOF
}

# --- worker: one dataset (run by parallel, possibly on another machine) ---------------------------
worker() {
  local out=$1 bin=$2 pipeline=$3 dataset=$4
  dataset=$(readlink -m "$dataset")
  local name
  name=$(basename "$dataset")
  local final="$out/$name" tmp="$out/.$name.tmp.$$"
  rm -rf "$out/.$name.tmp."*  # left by a killed run of this dataset
  mkdir -p "$tmp"
  local t0 t1 code=0
  t0=$(date +%s.%N)
  (cd "$tmp" && DATASET="$dataset" NAME="$name" BIN="$bin" bash -o pipefail -c "$pipeline" \
      >records.jsonl 2>stderr.log) || code=$?
  t1=$(date +%s.%N)
  local status=ok
  [[ $code -eq 0 ]] || status=failed
  local dest="$final"
  [[ $status == ok ]] || dest="$out/.failed/$name"
  "$py" - "$tmp" "$dataset" "$name" "$status" "$code" "$t0" "$t1" "$dest" "$(hostname)" <<'EOF'
import json, os, sys
tmp, dataset, name, status, code, t0, t1, dest, host = sys.argv[1:]
frames = 0
with open(os.path.join(tmp, "records.jsonl"), errors="replace") as f:
    frames = sum(1 for line in f if line.strip())
error = None
if status != "ok":
    with open(os.path.join(tmp, "stderr.log"), errors="replace") as f:
        lines = [l.rstrip("\n") for l in f if l.strip()]
    errs = [l for l in lines if "error:" in l]
    error = (errs or lines or ["exit code %s" % code])[-1]
rec = {"format": "binocle.batch/1", "dataset": dataset, "name": name, "status": status,
       "exit_code": int(code), "frames": frames, "seconds": round(float(t1) - float(t0), 3),
       "output": dest if status == "ok" else None, "error": error, "host": host}
with open(os.path.join(tmp, "summary.json"), "w") as f:
    f.write(json.dumps(rec) + "\n")
EOF
  # Into place: the old directory aside, the new one renamed onto the name, the old one removed.
  mkdir -p "$(dirname "$dest")"
  if [[ -e $dest ]]; then
    mv "$dest" "$dest.old.$$"
    mv "$tmp" "$dest"
    rm -rf "$dest.old.$$"
  else
    mv "$tmp" "$dest"
  fi
  cat "$dest/summary.json"
  return "$code"
}

if [[ ${1:-} == --worker ]]; then
  shift
  worker "$@"
  exit
fi

# --- main ---------------------------------------------------------------------------------------------
out="" pipeline=$default_pipeline bin="" jobs="" joblog="" resume=0 list="" table=0
ssh=()
datasets=()
die() { echo "batch.sh: error: $*" >&2; exit 2; }
while [[ $# -gt 0 ]]; do
  case $1 in
    -o|--out) out=${2:?}; shift 2 ;;
    --pipeline) pipeline=${2:?}; shift 2 ;;
    --bin) bin=${2:?}; shift 2 ;;
    --jobs) jobs=${2:?}; shift 2 ;;
    --sshlogin) ssh+=(--sshlogin "${2:?}"); shift 2 ;;
    --slf) ssh+=(--sshloginfile "${2:?}"); shift 2 ;;
    --joblog) joblog=${2:?}; shift 2 ;;
    --resume) resume=1; shift ;;
    --table) table=1; shift ;;
    --datasets) list=${2:?}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    --) shift; datasets+=("$@"); break ;;
    -*) die "unknown option $1 (see --help)" ;;
    *) datasets+=("$1"); shift ;;
  esac
done
[[ -n $out ]] || die "-o OUTDIR is required (see --help)"
if [[ -n $list ]]; then
  while IFS= read -r d; do [[ -n $d ]] && datasets+=("$d"); done < <(if [[ $list == - ]]; then cat; else cat "$list"; fi)
fi
[[ ${#datasets[@]} -gt 0 ]] || die "no dataset directories given"
[[ -z $jobs || $jobs =~ ^[0-9]+%?$ ]] || die "--jobs '$jobs': expected a number"
[[ $table -eq 1 ]] || command -v parallel >/dev/null || die "GNU parallel is not installed (apt-get install parallel)"
if [[ $table -eq 1 ]]; then
  bin=/nonexistent
elif [[ -z $bin ]]; then
  if [[ -x $repo/build/bin/binocle-rectify ]]; then bin=$repo/build/bin
  elif command -v binocle-rectify >/dev/null; then bin=$(dirname "$(command -v binocle-rectify)")
  else die "no binocle tools in $repo/build/bin or on PATH (give --bin DIR)"; fi
fi
bin=$(readlink -m "$bin")
mkdir -p "$out"
out=$(readlink -m "$out")
[[ -n $joblog ]] || joblog=$out/joblog
# Dataset names are output directory names: they must be unique.
dups=$(for d in "${datasets[@]}"; do basename "$(readlink -m "$d")"; done | sort | uniq -d | head -3)
[[ -z $dups ]] || die "datasets with the same directory name: $(echo $dups) (outputs would collide)"

args=(--joblog "$joblog" -q --will-cite)
[[ -z $jobs ]] || args+=(-j "$jobs")
[[ $resume -eq 0 ]] || args+=(--resume)
args+=("${ssh[@]}")
code=0
if [[ $table -eq 0 ]]; then
  printf '%s\n' "${datasets[@]}" | parallel "${args[@]}" "$self" --worker "$out" "$bin" "$pipeline" {} || code=$?
fi

# The table: every dataset given, from its newest summary (ok under OUTDIR/NAME, failed under .failed).
"$py" - "$out" "${datasets[@]}" <<'EOF' >&2 || code=$((code ? code : 4))
import json, os, sys
out, datasets = sys.argv[1], sys.argv[2:]
rows, bad = [], 0
for d in datasets:
    name = os.path.basename(os.path.abspath(d))
    best = None
    for p in (os.path.join(out, name, "summary.json"), os.path.join(out, ".failed", name, "summary.json")):
        if os.path.exists(p) and (best is None or os.path.getmtime(p) > os.path.getmtime(best)):
            best = p
    r = json.load(open(best)) if best else {"name": name, "status": "no result", "exit_code": None,
                                            "frames": 0, "seconds": 0, "error": "not run (or killed)"}
    bad += r["status"] != "ok"
    rows.append(r)
w = max([len(r["name"]) for r in rows] + [7])
print(f"{'dataset':<{w}}  {'status':<9}  {'exit':>4}  {'frames':>6}  {'seconds':>8}  error")
for r in rows:
    ec = "" if r["exit_code"] is None else str(r["exit_code"])
    print(f"{r['name']:<{w}}  {r['status']:<9}  {ec:>4}  {r['frames']:>6}  {r['seconds']:>8.2f}  {r.get('error') or ''}")
print(f"{len(rows)} datasets: {len(rows) - bad} ok, {bad} failed or without result")
sys.exit(4 if bad else 0)
EOF
# parallel's own exit status is the number of failed jobs (capped at 101) or > 101 for its errors.
if [[ $code -ne 0 ]]; then exit 4; fi
exit 0
