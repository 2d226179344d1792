"""Two touching unit spheres with four fingers (the bundled 3D example), as a dict."""

import json

from conftest import ROOT


def spheres_scene():
    return json.loads((ROOT / "examples" / "spheres2_four_fingers.json").read_text())
