"""Scratch: the SfM smoke test over COLMAP seeds -> sfm_seeds.json + a markdown table (registered / points3D)."""
import json, glob, os, re, statistics, sys
here = os.path.dirname(os.path.abspath(__file__))
rows = {}
for p in sorted(glob.glob(f"{here}/*_seed*/results.json")):
    ck, sc, seed = re.match(r"(\w+?)_s(\d+)_seed(\d+)", os.path.basename(os.path.dirname(p))).groups()
    for m, v in json.load(open(p))["results"].items():
        name = "sift" if m == "sift" else f"{ck} {'[1, 2]' if sc == '12' else 'one pass'}"
        rows.setdefault(name, {})[int(seed)] = (v["registered_images"], v["points3D"])
out = {k: {str(s): {"registered": r, "points3D": n} for s, (r, n) in sorted(v.items())} for k, v in rows.items()}
json.dump(out, open(sys.argv[1], "w"), indent=1)
seeds = sorted({s for v in rows.values() for s in v})
print("| method | " + " | ".join(f"seed {s}" for s in seeds) + " | mean registered | runs with 10/10 | mean 3D points |")
print("|---|" + "---|" * (len(seeds) + 3))
for k in ["sift", "shipped one pass", "shipped [1, 2]", "mix one pass", "mix [1, 2]"]:
    v = rows.get(k, {})
    cells = [f"{v[s][0]}/10 ({v[s][1]})" if s in v else "-" for s in seeds]
    regs = [r for r, _ in v.values()]
    print(f"| {k} | " + " | ".join(cells) + f" | {statistics.mean(regs):.1f} | {sum(r == 10 for r in regs)} of {len(regs)} | "
          f"{statistics.mean(n for _, n in v.values()):.0f} |")
