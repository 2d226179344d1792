"""(c) 3D: two touching unit spheres (mu = 0.8, 8-edge cones) held by the four fingers of
examples/spheres2_four_fingers.json (first kind only), plus a fifth finger moved over a sphere:
azimuth x elevation x which sphere. Heat maps are the slice with the fifth finger on sphere 1.
Writes results/spheres_fifth_finger/.

    python sweeps/spheres_fifth_finger.py
"""

from _common import ROOT, run_spec

if __name__ == "__main__":
    s = run_spec(ROOT / "sweeps" / "specs" / "spheres2_fifth_finger.json", "spheres_fifth_finger", slices={"sphere": 1})
    print({k: s[k] for k in ("placements", "counts", "seconds_this_run")})
