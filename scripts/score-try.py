#!/usr/bin/env python3
"""Scores one joint model's weights as README's issue-18 tries tables do, on the sets they use.

Usage: scripts/score-try.py WEIGHTS [LABEL]     (B=<scene-transformer binary>, DATA=<dir>)

DATA (default runs/tries) holds the sets, made once with (B = target/release/scene-transformer):
  $B generate --seed 77 --split test --count 200 --out $DATA/s77      # and --seed 0 -> s0, --seed 2024 -> s2024
  $B generate --seed 78 --split test --count 100 --counterfactuals 3 --out $DATA/p78
  $B import --format interaction --womd-like ../shared/data/interaction/tracks \
     --maps ../shared/data/interaction/maps --out $DATA/inter
  then links to the `*-val-*.scene` files of $DATA/inter in $DATA/inter-val, to those of
  DR_USA_Roundabout_FT in $DATA/inter-FT-val and of DR_USA_Intersection_EP0 in $DATA/inter-EP0-val.
Prints seed 77's minADE@8s by kind and against its anchors alone, CMP / MP on the others, the AV's
path to its goal, seeds 0 and 2024, the seed-78 pairs' reaction (future shown, goal only), and the
INTERACTION validation parts with their off-road rates; "below anchors" is against the same
weights' anchors alone (`eval --anchors-alone`) on each seed.
"""
import os, re, subprocess, sys
B = os.environ.get("B", "target/release/scene-transformer")
D = os.environ.get("DATA", "runs/tries")
W = sys.argv[1]
label = sys.argv[2] if len(sys.argv) > 2 else W
def run(*args):
    r = subprocess.run([B, "eval", "--weights", W, "--loss", "joint", *args], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"eval {args} failed: {r.stderr[-2000:]}")
    return r.stdout + r.stderr
def kinds(out):
    v = {}
    for k in ["all", "vehicle", "pedestrian", "cyclist"]:
        m = re.search(r"^\s+8s\s+%s\s+\d+\s+([\d.]+)" % k, out, re.M)
        v[k] = float(m.group(1)) if m else float("nan")
    return v
def cmp(out):
    m = re.search(r"\(CMP\) ([\d.]+) against ([\d.]+)", out)
    return f"{m.group(1)} / {m.group(2)}"
# The anchors alone of these weights (`--anchors-alone`), measured, not assumed.
anchors = {s: kinds(run("--scenes", f"{D}/{s}", "--anchors-alone"))["all"] for s in ["s77", "s0", "s2024"]}
row = {}
o = run("--scenes", f"{D}/s77")
k = kinds(o)
row["s77"] = f"{k['all']:.3f} ({k['vehicle']:.3f} / {k['pedestrian']:.3f} / {k['cyclist']:.3f})"
row["below anchors s77"] = f"{100*(1-k['all']/anchors['s77']):.1f} %"
row["CMP/MP"] = cmp(o)
m = re.search(r"depend on the AV\s+\d+ agents: CMP ([\d.]+) against MP ([\d.]+) \(([-+\d.]+) %\)", o)
row["dependent CMP/MP"] = f"{m.group(1)} / {m.group(2)} ({m.group(3)} %)" if m else "?"
m = re.search(r"true goals \(GCP, \d+ scenes\): ([\d.]+) m from its true future, anchors alone ([\d.]+) m \(([-+\d.]+) %\)", o)
row["AV goal path"] = f"{m.group(1)} ({m.group(3)} %)"
row["overlap"] = re.search(r"overlap rate: ([\d.]+)", o).group(1)
for s in ["s0", "s2024"]:
    k = kinds(run("--scenes", f"{D}/{s}"))
    row[s] = f"{k['all']:.3f} ({k['vehicle']:.3f} / {k['pedestrian']:.3f} / {k['cyclist']:.3f}), {100*(1-k['all']/anchors[s]):.1f} % below anchors"
def pairs(out):
    lines = out.splitlines()
    r = {}
    for l in lines:
        f = l.split()
        if l.startswith("  model ") and len(f) > 12:
            r["reaction"] = f"{f[5]} ({float(f[5])/float(f[6]):.2f}×; gain {f[8]})"
            r["still"] = f[9]
            r["all others"] = f"{f[11]} ({float(f[11])/float(f[13]):.2f}×)"
            r["AUC"] = " ".join(f[14:18])
            r["order"] = f[20]
        for iv in ["go-first", "yield", "stop", "brake-hard"]:
            if len(f) > 9 and f[0] == iv:
                r[iv] = f"{float(f[5])/float(f[6]):.2f}× ({f[8]})"
    return r
p = pairs(run("--counterfactuals", f"{D}/p78"))
row.update({"pairs " + a: b for a, b in p.items()})
g = pairs(run("--counterfactuals", f"{D}/p78", "--conditioning", "goal"))
row["goal only reaction"] = g.get("reaction", "?")
for name, d in [("INTERACTION val", "inter-val"), ("FT val (unseen)", "inter-FT-val"), ("EP0 val", "inter-EP0-val")]:
    o = run("--scenes", f"{D}/{d}")
    k = kinds(o)
    m = re.search(r"off-road rate of the vehicles' most likely future: ([\d.]+) \(recorded [\d.]+, cv ([\d.]+)", o)
    cv = re.search(r"^\s+8s\s+all\s+\d+\s+[\d.]+ \(\s*([\d.]+)\)", o, re.M)
    row[name] = f"{k['all']:.3f} (cv {cv.group(1)}, {100*(1-k['all']/float(cv.group(1))):.1f} % below), off-road {m.group(1)}"
print(f"== {label}")
for a, b in row.items():
    print(f"  {a}: {b}")
