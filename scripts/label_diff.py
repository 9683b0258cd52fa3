"""Label differences between two labelled template sets (same templates): per criterion the
share of cells whose verdict differs, the share of cells whose safety differs, and the share
of templates whose optimal cell differs."""
import json, sys
import numpy as np
from safetensors.numpy import load_file
from safetensors import safe_open

def load(p):
    t = load_file(p)
    with safe_open(p, "np") as f:
        meta = f.metadata()
    return t, meta

a, ma = load(sys.argv[1]); b, mb = load(sys.argv[2])
assert np.array_equal(np.nan_to_num(a["heights"], nan=-9), np.nan_to_num(b["heights"], nan=-9)) and np.array_equal(a["leg"], b["leg"])
crit = [kv.split("=") for kv in ma["criteria"].split(",")]
ra, rb = a["rejected"].astype(np.int64), b["rejected"].astype(np.int64)
n, cells = ra.shape
out = {"templates": int(n), "cells": int(n * cells)}
per = {}
for name, bit in crit:
    bit = int(bit)
    fa, fb = (ra & bit) != 0, (rb & bit) != 0
    per[name] = {"differs_pct": 100 * float(np.mean(fa != fb)), "a_pct": 100 * float(fa.mean()), "b_pct": 100 * float(fb.mean()),
                 "a_only_pct": 100 * float(np.mean(fa & ~fb)), "b_only_pct": 100 * float(np.mean(fb & ~fa))}
out["per_criterion"] = per
sa, sb = a["safe"] != 0, b["safe"] != 0
out["safe_differs_pct"] = 100 * float(np.mean(sa != sb))
out["safe_a_pct"], out["safe_b_pct"] = 100 * float(sa.mean()), 100 * float(sb.mean())
la, lb = a["label"], b["label"]
out["optimal_differs_pct"] = 100 * float(np.mean(la != lb))
out["no_safe_cell_a_pct"], out["no_safe_cell_b_pct"] = 100 * float(np.mean(la < 0)), 100 * float(np.mean(lb < 0))
# Mean distance of the optimum from the centre (cells), where both have one.
def dist(l):
    r, c = l // 15 - 7, l % 15 - 7
    return np.sqrt(r * r + c * c)
both = (la >= 0) & (lb >= 0)
out["mean_correction_cells_a"], out["mean_correction_cells_b"] = float(dist(la[both]).mean()), float(dist(lb[both]).mean())
if "terrain" in a:
    names = ma.get("terrain_names", "").split(",")
    out["optimal_differs_pct_per_terrain"] = {names[k]: (int(np.sum(a["terrain"] == k)), 100 * float(np.mean((la != lb)[a["terrain"] == k])))
                                             for k in np.unique(a["terrain"])}
out["swing"] = [json.loads(ma.get("heuristic_params", "{}")).get("swing", "arc"), json.loads(mb.get("heuristic_params", "{}")).get("swing", "arc")]
print(json.dumps(out, indent=1))
