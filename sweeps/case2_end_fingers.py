"""(a) The paper's case 2 (three unit discs in a line, mu = 1) with its two end fingers each moved all
around its own disc (1 degree steps, sweeps/specs/case2_end_fingers.json), and a zoom on the region where
the first kind holds (0.25 degree steps). Writes results/case2_end_fingers/ and results/case2_end_fingers_zoom/.

    python sweeps/case2_end_fingers.py
"""

import json

from _common import ROOT, run_spec

if __name__ == "__main__":
    spec = json.loads((ROOT / "sweeps" / "specs" / "case2_end_fingers.json").read_text())
    s = run_spec(spec, "case2_end_fingers")
    print("full:", {k: s[k] for k in ("placements", "counts", "seconds_this_run")})
    spec["axes"][0]["values"] = {"start": 165, "stop": 195, "num": 121, "endpoint": True}
    spec["axes"][1]["values"] = {"start": -15, "stop": 15, "num": 121, "endpoint": True}
    s = run_spec(spec, "case2_end_fingers_zoom")
    print("zoom:", {k: s[k] for k in ("placements", "counts", "seconds_this_run")})
