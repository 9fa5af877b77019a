"""MMA@3 per HPatches-layout sequence (mean over its pairs 1-k, and each pair) from benchmark=hpatches results.json
files: usage hp_seq.py RESULTS..."""
import json, sys
from collections import defaultdict
for path in sys.argv[1:]:
    r = json.load(open(path))["results"]
    for m, res in r.items():
        k = [float(t) for t in res["thresholds"]].index(3.0)
        seq = defaultdict(list)
        for e in res["per_pair"]:
            seq[e["sequence"]].append(100 * e["accuracy"][k])
        print(path, m, {s: (round(sum(v) / len(v), 1), [round(x) for x in v]) for s, v in sorted(seq.items())})
