import json, sys, numpy as np
def pick(st, rule, tau):
    st = np.array(st)
    col = {"mnn": 0, "r09": 1, "r08": 2, "sim": 3}[rule]
    v = st[:, col]
    best = int(v.argmax())
    return best if v[best] >= tau * v[0] and best != 0 else 0
for f in sys.argv[1:]:
    R = json.load(open(f))
    print("==", f, len(R), "pairs; identity", round(100*np.mean([r["stats"][0][4] for r in R]), 1), "oracle", round(100*np.mean([max(s[4] for s in r["stats"]) for r in R]), 1))
    for rule in ("mnn", "r09", "r08", "sim"):
        line = []
        for tau in (1.0, 1.1, 1.25, 1.5, 2.0):
            mma = np.mean([r["stats"][pick(r["stats"], rule, tau)][4] for r in R])
            line.append(f"t{tau}:{100*mma:.1f}")
        print(f"  {rule}: " + " ".join(line))
