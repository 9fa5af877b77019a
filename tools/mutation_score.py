"""Mutation score of the last ``make mutate`` per module, from mutmut's result files under ``mutants/``.

Prints a markdown table (mutants, killed, survived, no covering test, timeouts, not yet checked: a run cut by its
time budget continues where it stopped next time) and the surviving mutants by name (``mutmut show NAME`` prints
the diff).
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

# mutmut's exit codes (mutmut.stats.status_by_exit_code)
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", 36: "timeout",
          24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout", None: "not checked", -11: "segfault",
          -9: "segfault", 37: "killed"}
COLUMNS = ("killed", "survived", "no tests", "timeout", "not checked")


def main(mutants: str = "mutants") -> int:
    metas = sorted(Path(mutants).glob("src/**/*.py.meta"))
    if not metas:
        print(f"no mutmut results under {mutants}/ (run `make mutate` first)")
        return 1
    rows, survivors = [], []
    for meta in metas:
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        if not codes:
            continue
        status = {k: STATUS.get(v, "suspicious") for k, v in codes.items()}
        n = Counter(status.values())
        checked = n["killed"] + n["survived"]
        score = f"{100 * n['killed'] / checked:.0f} %" if checked else "-"
        rows.append([meta.relative_to(mutants).as_posix()[: -len(".meta")], str(len(codes))]
                    + [str(n[c]) for c in COLUMNS] + [score])
        survivors += sorted(k for k, s in status.items() if s == "survived")
    print("| module | mutants | " + " | ".join(COLUMNS) + " | killed / (killed + survived) |")
    print("|---|" + "---|" * (len(COLUMNS) + 2))
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print(f"\nsurvivors ({len(survivors)}; `mutmut show NAME`):")
    for s in survivors:
        print(f"  {s}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
