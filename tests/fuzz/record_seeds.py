#!/usr/bin/python3
"""Seeds of the record harnesses (tests/fuzz/fuzz_records_*): records the tools wrote, with their
paths pointed at the harnesses' fixture (fuzz_records.hpp) and long lists thinned so a seed stays
under fuzz.sh's -max_len. Usage: record_seeds.py OUT_DIR NAME RECORDS.jsonl [MAX_LINES]"""
import json
import os
import sys

FIX = "/tmp/binocle-fuzz-records/"
IMAGE = {"left": "l.png", "left_off": "l.png", "left_raw": "l.png",
         "right": "r.png", "right_off": "r.png", "right_raw": "r.png", "disparity": "d.pfm"}
MAX_LIST = 12


def thin(v):
    if isinstance(v, list):
        if len(v) > MAX_LIST:
            step = len(v) / MAX_LIST
            v = [v[int(i * step)] for i in range(MAX_LIST)]
        return [thin(x) for x in v]
    if isinstance(v, dict):
        return {k: thin(x) for k, x in v.items()}
    return v


def rewrite(rec):
    for key, name in IMAGE.items():
        if isinstance(rec.get(key), str):
            rec[key] = FIX + name
    if isinstance(rec.get("rig"), str):
        rec["rig"] = FIX + ("rig.yaml" if "right" in rec else "mono.yaml")
    for key in ("truth", "ply", "overlay", "heading_overlay"):
        rec.pop(key, None)
    return thin(rec)


out_dir, name, path = sys.argv[1], sys.argv[2], sys.argv[3]
max_lines = int(sys.argv[4]) if len(sys.argv) > 4 else 3
lines = [json.dumps(rewrite(json.loads(l)), separators=(",", ":")) for l in open(path) if l.strip()][:max_lines]
os.makedirs(out_dir, exist_ok=True)
text = "\n".join(lines) + "\n"
assert len(text) < 65536, (path, len(text))
open(os.path.join(out_dir, name), "w").write(text)
