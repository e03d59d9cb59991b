"""Agreement of several runs with the paper's Table I, column by column.

For each results directory (its `results.json`): per algorithm, the rows whose mean over seeds lies inside the
paper's mean ± std, and the mean absolute gap |ours − paper| over the rows; then the totals. Seeds can be cut to
the first K of each cell (`--seeds K`), so that a 2-seed screen is compared with a 5-seed run on equal terms.

    python3 scripts/compare_readings.py [--seeds K] [--table N] NAME=DIR ...
"""

import json
import sys
import tomllib


def main() -> None:
    args = sys.argv[1:]
    seeds, table = None, 1
    while args and args[0].startswith("--"):
        flag, value = args[0], args[1]
        args = args[2:]
        if flag == "--seeds":
            seeds = int(value)
        elif flag == "--table":
            table = int(value)
    paper = tomllib.load(open(f"data/paper/table-{table}.toml", "rb"))
    cols = [c["algorithm"] for c in paper["columns"]]
    names = {c["algorithm"]: c["name"] for c in paper["columns"]}
    runs = []
    for a in args:
        name, d = a.split("=", 1)
        r = json.load(open(f"{d}/results.json"))
        t = next(t for t in r["tables"] if t["table"] == table)
        vals = {}
        for (alg, row), agg in t["values"]:
            f = agg["finals"][:seeds] if seeds else agg["finals"]
            vals[(alg, row)] = sum(f) / len(f)
        runs.append((name, vals))
    print("| column | " + " | ".join(f"{n}: inside, mean gap" for n, _ in runs) + " |")
    print("|---|" + "---|" * len(runs))
    totals = [[0, 0, 0.0] for _ in runs]
    for c in cols:
        cells = []
        for k, (_, vals) in enumerate(runs):
            inside, n, gap = 0, 0, 0.0
            for i, row in enumerate(paper["rows"]):
                v = vals.get((c, row["env"]))
                if v is None:
                    continue
                m, s = row["mean"][cols.index(c)], row["std"][cols.index(c)]
                inside += abs(v - m) <= s
                n += 1
                gap += abs(v - m)
            totals[k][0] += inside
            totals[k][1] += n
            totals[k][2] += gap
            cells.append(f"{inside}/{n}, {gap / n:.1f}" if n else "n/a")
        print(f"| {names[c]} | " + " | ".join(cells) + " |")
    print("| all | " + " | ".join(f"{i}/{n}, {g / n:.1f}" if n else "n/a" for i, n, g in totals) + " |")


if __name__ == "__main__":
    main()
