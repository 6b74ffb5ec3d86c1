#!/usr/bin/env bash
# Hashes of fits, CLI outputs, a cost export and an offline replay (timings stripped), to check
# that a refactor changes nothing: run it before and after, then diff the two hashes.txt.
# Usage: scripts/fingerprint.sh OUT_DIR   (after scripts/bootstrap.sh; about 25 s)
set -euo pipefail
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
L="$ROOT/.venv/bin/lirl"
PY="$ROOT/.venv/bin/python"
D=${1:?usage: scripts/fingerprint.sh OUT_DIR}; rm -rf "$D"; mkdir -p "$D"; cd "$D"
$L world objectworld --size 16 --colors 2 --seed 0 --out w.npz
$L demos --world w.npz --count 24 --length 8 --negative-fraction 0.3 --seed 1 --out d.npz
for a in lirl gpirl maxent mmp; do $L fit --world w.npz --demos d.npz --algorithm $a --out r_$a.npy >/dev/null 2>&1; done
$L fit --world w.npz --demos d.npz --algorithm lirl --option estimate_proficiency=true --out r_prof.npy >/dev/null 2>&1
$L fit --world w.npz --demos d.npz --algorithm lirl --option scheme=\"single\" --out r_single.npy >/dev/null 2>&1
$L evd --world w.npz --reward r_lirl.npy > evd.txt
$L world mapgen --kind rooms --width 24 --height 24 --seed 0 --out m.npz
$L demos --world m.npz --count 20 --length 12 --negative-fraction 0.3 --seed 2 --out md.npz
$L fit --world m.npz --demos md.npz --algorithm lirl --out mr.npy >/dev/null 2>&1
$L export mr.npy --world m.npz --out exp >/dev/null
$L replay "$ROOT/bags/sample_session" --offline --out rep >/dev/null 2>&1
"$PY" - <<'PY'
import json; s=json.load(open("rep/summary.json"))
def strip(o):
    if isinstance(o, dict): return {k: strip(v) for k, v in o.items() if not any(t in k for t in ("time","seconds","wall","duration","_s"))}
    if isinstance(o, list): return [strip(v) for v in o]
    return o
json.dump(strip(s), open("rep/summary.stripped.json","w"), sort_keys=True, indent=1)
PY
"$PY" -c "
import csv;r=list(csv.DictReader(open('rep/evd.csv')));w=csv.writer(open('rep/evd.stripped.csv','w'))
[w.writerow([v for k,v in row.items() if 'second' not in k and 'time' not in k]) for row in r]"
rm -f rep/summary.json rep/*.png rep/evd.csv
find . -type f ! -name '*.png' | sort | xargs sha256sum > hashes.txt
cat hashes.txt
