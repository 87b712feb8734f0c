#!/usr/bin/env python3
"""The median (min–max) table of an interleaved A/B (bench/ab_bench.sh's JSON lines).

    python3 bench/ab_table.py OUT.jsonl [BEFORE_LABEL AFTER_LABEL]
"""
import json
import statistics
import sys


def figures(result, bench):
    """(row name, value) pairs of one benchmark result."""
    if bench == "sim":
        yield "`bench sim --scene 2 --beams 60`: env steps/s (M)", result["steps_per_sec"] / 1e6
    elif bench == "learner":
        yield "`bench learner` (TD3 256×256, batch 256, 1 thread): updates/s", result["updates_per_sec"]
    else:
        for rt in result["round_trip"]:
            yield f"`bench transport`: {rt['transport']} round trip, batch {rt['batch']}, p50 µs", rt["p50_us"]
        for w in result["weights"]:
            yield f"`bench transport`: {w['transport']} weight broadcast (64×64 actor), p50 µs", w["p50_us"]


def main():
    path = sys.argv[1]
    labels = sys.argv[2:4] if len(sys.argv) >= 4 else ["before", "after"]
    rows, loads = {}, []
    for line in open(path):
        rec = json.loads(line)
        loads.append(rec["load"])
        for name, value in figures(rec["result"], rec["bench"]):
            rows.setdefault(name, {"before": [], "after": []})[rec["tag"]].append(value)
    rounds = max(len(v["before"]) for v in rows.values())
    print(f"| benchmark ({rounds} rounds) | {labels[0]} | {labels[1]} | after / before (medians) |")
    print("|---|---|---|---|")
    for name, v in rows.items():
        cells = []
        digits = 3 if max(v["before"] + v["after"]) < 10 else 1
        for tag in ("before", "after"):
            xs = v[tag]
            cells.append(f"{statistics.median(xs):.{digits}f} ({min(xs):.{digits}f}–{max(xs):.{digits}f})")
        ratio = statistics.median(v["after"]) / statistics.median(v["before"])
        print(f"| {name} | {cells[0]} | {cells[1]} | {ratio:.2f} |")
    print(f"\nload average (1 min) at the measurements: {min(map(float, loads)):.2f}–{max(map(float, loads)):.2f}")


if __name__ == "__main__":
    main()
