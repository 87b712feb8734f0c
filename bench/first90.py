"""First episode with sliding-50 success >= 80 % and >= 90 % (counted from episode 50)
in each run directory's episodes.csv, with its env step and wall time; and where the
run stood when it ended. Used by bench/run_up.sh (docs/results.md, "Speed of the
default run").

    python3 bench/first90.py RUN_DIR [RUN_DIR ...]
"""

import csv
import sys


def first(rows, threshold):
    return next(
        (r for r in rows if int(r["episode"]) >= 50 and float(r["success_rate_50"]) >= threshold),
        None,
    )


for d in sys.argv[1:]:
    with open(f"{d}/episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        print(f"{d}: no episode yet")
        continue
    last = rows[-1]
    out = [
        d.rstrip("/").split("/")[-1],
        f"episodes {len(rows)}",
        f"last {float(last['success_rate_50']):.2f}",
        f"wall {float(last['wall_time_s']):.0f}s",
        f"steps {last['env_step']}",
    ]
    for th in (0.8, 0.9):
        hit = first(rows, th)
        at = f"ep {hit['episode']} step {hit['env_step']} t {float(hit['wall_time_s']):.1f}s" if hit else "never"
        out.append(f"{int(th * 100)}%: {at}")
    print(" | ".join(out))
