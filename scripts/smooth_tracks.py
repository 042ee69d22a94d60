#!/usr/bin/env python3
"""Random smooth tracks as an `aerodash eval --tasks` file (standard library only).

Each track starts at rest at a point uniform in ±10 m per axis and flies 3 to 6 legs, each 5 to
15 m long (uniform); the first leg's direction is uniform (its vertical part halved), and every
later leg turns from the one before by an angle uniform in [0, --max-turn-deg] about a random axis
perpendicular to it. The last point is the goal; start and goal headings are uniform in ±π.

    python3 scripts/smooth_tracks.py --seed 1 --n 300 --out tracks.json
    aerodash eval --controller policy --policy policies/s2s --tasks tracks.json --seed 1 \
        --randomize-dynamics --out eval_tracks.json
"""
import argparse
import json
import math
import random


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--n", type=int, default=300, help="number of tracks")
    ap.add_argument("--max-turn-deg", type=float, default=45.0, help="largest turn between legs [deg]")
    ap.add_argument("--out", required=True, help="tasks file to write")
    a = ap.parse_args()
    rng = random.Random(a.seed)

    def unit():
        while True:
            v = [rng.gauss(0, 1) for _ in range(3)]
            v[2] *= 0.5
            m = math.sqrt(sum(x * x for x in v))
            if m > 1e-6:
                return [x / m for x in v]

    def turn(d, ang):
        u = unit()
        dot = sum(x * y for x, y in zip(u, d))
        p = [x - dot * y for x, y in zip(u, d)]
        m = math.sqrt(sum(x * x for x in p))
        p = [x / m for x in p]
        return [math.cos(ang) * x + math.sin(ang) * y for x, y in zip(d, p)]

    tasks = []
    for i in range(a.n):
        legs = rng.randint(3, 6)
        p = [rng.uniform(-10, 10) for _ in range(3)]
        d = unit()
        pts = [p]
        for j in range(legs):
            if j > 0:
                d = turn(d, math.radians(rng.uniform(0, a.max_turn_deg)))
            length_m = rng.uniform(5, 15)
            p = [x + length_m * y for x, y in zip(p, d)]
            pts.append(p)
        tasks.append({
            "id": f"t{i:04d}",
            "start": {"position": pts[0], "velocity": [0, 0, 0], "heading": rng.uniform(-math.pi, math.pi)},
            "waypoints": pts[1:-1],
            "goal": {"position": pts[-1], "heading": rng.uniform(-math.pi, math.pi)},
        })
    with open(a.out, "w") as f:
        json.dump({"tasks": tasks}, f)


if __name__ == "__main__":
    main()
