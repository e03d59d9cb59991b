"""Where each learner's learning curve flattens, from a results directory's per-cell records.

For each (algorithm, L): the mean over seeds of the epoch's mean test return, smoothed with a centred window of
5 epochs; the curve has flattened at the first epoch from which it stays within `TOL` return units of its final
value (the mean of its last 10 epochs). Also printed: the rise over the last 20 epochs (final value minus the
smoothed value 20 epochs before the end), which says whether a longer budget would still change the number.

    python3 scripts/curve_flatten.py docs/results/paper [TOL]
"""

import csv
import glob
import json
import sys
from collections import defaultdict


def main() -> None:
    out = sys.argv[1]
    tol = float(sys.argv[2]) if len(sys.argv) > 2 else 5.0
    curves = defaultdict(list)
    for summary in glob.glob(f"{out}/cells/*/summary.json"):
        s = json.load(open(summary))
        c = s["config"]
        if not c.get("size"):
            continue
        with open(summary.replace("summary.json", "records.csv")) as f:
            ys = [float(r["eval_mean"]) for r in csv.DictReader(f)]
        if ys:
            curves[(c["algorithm"], c["size"])].append(ys)
    print(f"| algorithm | L | seeds | epochs | final (last 10) | flat from epoch (±{tol:g}) | rise over last 20 |")
    print("|---|---|---|---|---|---|---|")
    for (alg, size), runs in sorted(curves.items()):
        n = min(len(r) for r in runs)
        mean = [sum(r[e] for r in runs) / len(runs) for e in range(n)]
        sm = []
        for e in range(n):
            w = mean[max(0, e - 2) : e + 3]
            sm.append(sum(w) / len(w))
        final = sum(mean[-10:]) / len(mean[-10:])
        flat = next((e for e in range(n) if all(abs(v - final) <= tol for v in sm[e:])), None)
        rise = final - sm[max(0, n - 21)]
        where = "not within the band even at the end" if flat is None else str(flat)
        print(f"| {alg} | {size} | {len(runs)} | {n} | {final:.1f} | {where} | {rise:+.1f} |")


if __name__ == "__main__":
    main()
