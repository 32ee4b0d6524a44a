"""Connects to a Mortar server, prints what it serves and traces a few rays down onto the scene.

    PYTHONPATH=build/python /usr/bin/python3 build/python/example.py --server 127.0.0.1:50051
"""

import argparse

import numpy as np

import mortar_client


def main():
    """Prints the scene summary, then the hits and occlusion of rays along the bbox diagonal."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default="127.0.0.1:50051", help="mortard's HOST:PORT")
    parser.add_argument("--rays", type=int, default=5, help="how many rays to trace")
    args = parser.parse_args()

    with mortar_client.Client(args.server, deadline=60) as client:
        client.wait_for_serving(30)
        info = client.scene_info()
        box = info.bbox
        print(f"{info.facet_count} facets, {info.vertex_count} vertices in {info.chunk_count} "
              f"chunks on {info.ranks} ranks ({info.mode.vertex_frame}, "
              f"{'robust' if info.mode.robust else 'fast'})")
        print(f"bbox x {box.min_x:.3f}..{box.max_x:.3f}  y {box.min_y:.3f}..{box.max_y:.3f}  "
              f"z {box.min_z:.3f}..{box.max_z:.3f}")

        # Straight down from 10 m above the box, at points along its diagonal.
        f = (np.arange(args.rays) + 0.5) / args.rays
        origins = np.column_stack([box.min_x + f * (box.max_x - box.min_x),
                                   box.min_y + f * (box.max_y - box.min_y),
                                   np.full(args.rays, box.max_z + 10)])
        directions = np.tile([0.0, 0.0, -1.0], (args.rays, 1))
        hits = client.intersect(origins, directions)
        # Half way to the ground, nothing should be in the way: a bounded shadow-ray query.
        blocked = client.occluded(origins, directions, tfar=np.where(hits.hit, hits.t / 2, 1))
        for i in range(args.rays):
            if not hits.hit[i]:
                print(f"ray {i}: miss")
                continue
            x, y, z = origins[i] + hits.t[i] * directions[i]
            print(f"ray {i}: facet {hits.facet[i]} at t = {hits.t[i]:.6f} "
                  f"({x:.3f}, {y:.3f}, {z:.3f}), normal {np.round(hits.normal[i], 4)}, "
                  f"blocked half way: {bool(blocked[i])}")
        print(f"{int(hits.hit.sum())} of {args.rays} rays hit; server traced "
              f"{client.last_stats.chunk_visits} chunk visits for the occlusion rays")


if __name__ == "__main__":
    main()
