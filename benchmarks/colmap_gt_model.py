#!/usr/bin/env python3
"""The input model of COLMAP's point_triangulator for the peer runs: the ground-truth poses of the images of a
COLMAP database, with the database's image ids, one camera (the first of a cameras.txt) and no points.
Usage: colmap_gt_model.py DATABASE POSES_FILE CAMERAS_TXT OUT_DIR [EXCLUDED_IMAGE_NAME]
(POSES_FILE: geoloc's poses format, docs/formats/poses.md, convention cam_from_world.)"""
import os
import sqlite3
import sys

db, poses, cams, out = sys.argv[1:5]
excluded = sys.argv[5] if len(sys.argv) > 5 else None
if "# convention: cam_from_world" not in open(poses).read():
    sys.exit(f"{poses}: expected '# convention: cam_from_world'")
ids = dict((n, i) for i, n in sqlite3.connect(db).execute("select image_id, name from images"))
cam = [l for l in open(cams) if l.strip() and not l.startswith("#")][0].split()
os.makedirs(out, exist_ok=True)
open(os.path.join(out, "cameras.txt"), "w").write("1 " + " ".join(cam[1:]) + "\n")
with open(os.path.join(out, "images.txt"), "w") as f:
    for line in open(poses):
        if line.startswith("#") or not line.strip():
            continue
        name, *v = line.split()
        if name in ids and name != excluded:
            f.write(f"{ids[name]} {' '.join(v)} 1 {name}\n\n")
open(os.path.join(out, "points3D.txt"), "w").close()
