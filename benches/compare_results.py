#!/usr/bin/env python3
"""Compare two design result.json files number by number.

Usage: benches/compare_results.py BASELINE.json NEW.json [--rel 1e-12]

Walks both JSON documents in step (same keys, same list lengths, same
strings) and compares every number: prints how many are bit-identical, the
largest relative difference |a - b| / max(|a|, |b|) and where it is, and
exits 1 if any number differs by more than --rel (default 1e-12, the bound
a speed-up must keep to) or the structure differs. Used for the before/after check
of the January and July reference designs; a timing-free correctness check.
"""
import json
import sys


def walk(a, b, path, out):
    if isinstance(a, bool) or isinstance(b, bool):
        if a != b:
            out["mismatch"].append(f"{path}: {a!r} != {b!r}")
        return
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        out["numbers"] += 1
        if a == b:
            out["identical"] += 1
            return
        scale = max(abs(a), abs(b))
        rel = abs(a - b) / scale if scale > 0 else 0.0
        if rel > out["max_rel"]:
            out["max_rel"], out["where"] = rel, f"{path}: {a!r} vs {b!r}"
        return
    if type(a) is not type(b):
        out["mismatch"].append(f"{path}: {type(a).__name__} vs {type(b).__name__}")
        return
    if isinstance(a, dict):
        if a.keys() != b.keys():
            out["mismatch"].append(f"{path}: keys {sorted(a.keys() ^ b.keys())}")
        for k in a.keys() & b.keys():
            walk(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, list):
        if len(a) != len(b):
            out["mismatch"].append(f"{path}: {len(a)} vs {len(b)} items")
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", out)
    elif a != b:
        out["mismatch"].append(f"{path}: {a!r} != {b!r}")


def main():
    args = sys.argv[1:]
    rel_bound = 1e-12
    if "--rel" in args:
        i = args.index("--rel")
        rel_bound = float(args[i + 1])
        del args[i : i + 2]
    if len(args) != 2:
        sys.exit(__doc__)
    with open(args[0]) as f:
        a = json.load(f)
    with open(args[1]) as f:
        b = json.load(f)
    out = {"numbers": 0, "identical": 0, "max_rel": 0.0, "where": "", "mismatch": []}
    walk(a, b, "$", out)
    print(
        f"{args[1]}: {out['identical']} of {out['numbers']} numbers bit-identical; "
        f"largest relative difference {out['max_rel']:.3e}"
        + (f" at {out['where']}" if out["where"] else "")
    )
    for m in out["mismatch"][:20]:
        print("  structure:", m)
    if out["mismatch"] or out["max_rel"] > rel_bound:
        sys.exit(1)


if __name__ == "__main__":
    main()
