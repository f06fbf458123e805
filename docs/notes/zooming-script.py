#!/usr/bin/env python3
"""The bench's 1000-zooming-stroke generator (bench/src/main.rs, seed 0x9E3779B97F4A7C15) as a
stroke script, so a release `tripaint paint` can build the history the scrub measurement loads:
  python3 docs/notes/zooming-script.py 1000 > zooming.json
  tripaint paint zooming.json -o zooming.tri"""
import json, math, sys

M = (1 << 64) - 1
state = 0x9E3779B97F4A7C15

def nxt():
    """xorshift64*, as the bench's Rng."""
    global state
    state ^= state >> 12
    state ^= (state << 25) & M
    state ^= state >> 27
    return (((state * 0x2545F4914F6CDD1D) & M) >> 11) / float(1 << 53)

def rng(lo, hi):
    return lo + (hi - lo) * nxt()

def stroke():
    zoom = 10 ** rng(0.0, 4.0)
    center = [rng(0.0, 1000.0), rng(0.0, 1000.0)]
    n = int(rng(15.0, 61.0))
    p = [rng(-300.0, 300.0), rng(-250.0, 250.0)]
    heading = rng(0.0, math.tau)
    step = rng(2.0, 8.0)
    pts = []
    for _ in range(n):
        heading += rng(-0.4, 0.4)
        p = [p[0] + math.cos(heading) * step, p[1] + math.sin(heading) * step]
        pts.append([center[0] + p[0] / zoom, center[1] + p[1] / zoom, rng(0.5, 1.0)])
    soft = nxt() >= 0.5
    brush = {"kind": "soft", "hardness": rng(0.0, 0.9)} if soft else {"kind": "hard"}
    alpha = 1.0 if nxt() < 0.5 else rng(0.2, 0.9)
    color = [nxt(), nxt(), nxt(), alpha]
    brush["radius"] = rng(4.0, 40.0)
    brush["color"] = color
    view = {"center": center, "zoom": zoom, "width": 1000, "height": 800}
    return {"stroke": {"brush": brush, "view": view, "points": pts}}

n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
print(json.dumps({"version": 1, "canvas": {"width": 1000.0, "height": 1000.0, "background": [1, 1, 1, 1]},
                  "events": [stroke() for _ in range(n)]}))
