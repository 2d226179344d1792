"""(b) Three unit discs in a line, mu = 1, one finger per disc, all three rim angles on a 48^3 grid.
Heat maps are slices at the centre finger on top of its disc (90 deg); marginals.png shows every axis.
Writes results/line3_three_fingers/.

    python sweeps/line3_three_fingers.py
"""

from _common import ROOT, run_spec

if __name__ == "__main__":
    s = run_spec(
        ROOT / "sweeps" / "specs" / "line3_three_fingers.json", "line3_three_fingers", slices={"angle_2": 307.5}
    )
    print({k: s[k] for k in ("placements", "counts", "seconds_this_run")})
