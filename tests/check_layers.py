#!/usr/bin/env python3
"""The floors of lib/binocle (docs/architecture.md) against the includes: every file listed once,
every '#include "binocle/X.hpp"' of a file on floor F naming a file on a floor F may include, and
nothing in lib/ including the tools' boundary header. Exit 1 with one line per problem."""
import pathlib
import re
import sys

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()
doc = (root / "docs" / "architecture.md").read_text(encoding="utf-8")
lib = root / "lib" / "binocle"

allowed, floor_of, problems = {}, {}, []
for line in doc.splitlines():
    cells = [c.strip() for c in line.strip().strip("|").split("|")] if line.startswith("|") else []
    if len(cells) == 2 and re.fullmatch(r"[a-z]+", cells[0]) and "," in cells[1] + ",":
        names = [n.strip() for n in cells[1].split(",")]
        if all(re.fullmatch(r"[a-z]+", n) for n in names):
            allowed[cells[0]] = set(names)
    elif len(cells) == 3 and re.fullmatch(r"`[a-z0-9_/]+`", cells[0]):
        name = cells[0].strip("`")
        if name in floor_of:
            problems.append(f"docs/architecture.md: {name} is listed twice")
        floor_of[name] = cells[1]

for name, floor in floor_of.items():
    if floor not in allowed:
        problems.append(f"docs/architecture.md: {name} is on floor '{floor}', which the floor table lacks")

include = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)
sources = sorted(p for p in lib.rglob("*") if p.suffix in (".hpp", ".cpp"))
for path in sources:
    stem = str(path.relative_to(lib).with_suffix(""))
    rel = path.relative_to(root)
    if stem not in floor_of:
        problems.append(f"{rel}: not in docs/architecture.md's floors")
        continue
    floor = floor_of[stem]
    for target in include.findall(path.read_text(encoding="utf-8", errors="replace")):
        if target.startswith("common/"):
            problems.append(f"{rel}: includes the tools' boundary header {target}")
            continue
        if not target.startswith("binocle/"):
            continue
        other = target[len("binocle/"):].rsplit(".", 1)[0]
        if other not in floor_of:
            problems.append(f"{rel}: includes {target}, which is not in docs/architecture.md's floors")
        elif floor_of[other] not in allowed.get(floor, set()):
            problems.append(f"{rel}: a '{floor}' file includes {target} ('{floor_of[other]}')")

listed = {str(p.relative_to(lib).with_suffix("")) for p in sources}
for name in floor_of:
    if name not in listed:
        problems.append(f"docs/architecture.md: {name} is listed but lib/binocle has no such file")

for p in problems:
    print(p)
print(f"{len(sources)} files, {len(floor_of)} listed, {len(problems)} problem(s)", file=sys.stderr)
sys.exit(1 if problems else 0)
