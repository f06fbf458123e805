#!/usr/bin/env python3
"""Writes a stroke script in the spirit of the paper's Figure 1: soft background gradients
under sharp hard letters. `python3 figure1.py > figure1.json; tripaint paint figure1.json -o figure1.tri`"""
import json

W, H = 1200.0, 800.0
view = {"center": [W / 2, H / 2], "zoom": 1.0, "width": 1200, "height": 800}
events = []

def stroke(kind, radius, color, points, hardness=None):
    brush = {"kind": kind, "radius": radius, "color": color}
    if hardness is not None:
        brush["hardness"] = hardness
    events.append({"stroke": {"brush": brush, "view": view, "points": points}})

# Soft background washes.
stroke("soft", 260.0, [0.98, 0.78, 0.45, 0.9], [[100, 150], [600, 100], [1100, 180]], 0.1)
stroke("soft", 280.0, [0.45, 0.65, 0.95, 0.8], [[150, 700], [650, 760], [1150, 650]], 0.05)
stroke("soft", 200.0, [0.85, 0.45, 0.75, 0.6], [[950, 420], [1100, 380]], 0.2)
stroke("soft", 160.0, [0.55, 0.9, 0.6, 0.5], [[200, 420], [320, 460]], 0.2)

ink = [0.08, 0.08, 0.12, 1.0]
r = 22.0
# T
stroke("hard", r, ink, [[220, 250], [420, 250]])
stroke("hard", r, ink, [[320, 250], [320, 560]])
# R
stroke("hard", r, ink, [[500, 560], [500, 250], [610, 250], [660, 290], [660, 360], [610, 400], [500, 400]])
stroke("hard", r, ink, [[580, 400], [680, 560]])
# I
stroke("hard", r, ink, [[780, 250], [880, 250]])
stroke("hard", r, ink, [[830, 250], [830, 560]])
stroke("hard", r, ink, [[780, 560], [880, 560]])
# A red underline with pressure.
stroke("hard", 14.0, [0.85, 0.12, 0.1, 1.0], [[220, 640, 0.3], [500, 655, 1.0], [880, 640, 0.4]])

print(json.dumps({"version": 1,
                  "canvas": {"width": W, "height": H, "background": [1, 1, 1, 1]},
                  "events": events}, indent=1))
