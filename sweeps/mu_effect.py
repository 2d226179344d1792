"""(d) The effect of mu on where each kind of AFC holds: the fraction of placements with each kind as mu
goes from 0.1 to 1.5, for three discs in a line with one finger per disc (24^3 rim angles per mu) and for
the paper's case 2 with its two end fingers (120^2 rim angles per mu). Writes results/mu_effect/.

    python sweeps/mu_effect.py
"""

import json
import tempfile
import time

import numpy as np

from _common import RESULTS, ROOT, machine

from afc_jax.sweep import run_sweep

MU = {"start": 0.1, "stop": 1.5, "num": 15}


def fractions(spec_file, num):
    spec = json.loads((ROOT / "sweeps" / "specs" / spec_file).read_text())
    for a in spec["axes"]:
        a["values"]["num"] = num
    spec["axes"].append({"name": "mu", "kind": "mu", "values": MU})
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_sweep(spec, tmp, samples_out=0)
        wall = time.perf_counter() - t0
        d = np.load(f"{tmp}/sweep.npz")
        other = tuple(range(d["second_kind"].ndim - 1))
        return {
            "mu": d["axis_mu"].round(3).tolist(),
            "placements_per_mu": int(np.prod(d["second_kind"].shape[:-1])),
            "first_kind_fraction": d["first_kind_all"].mean(axis=other).round(5).tolist(),
            "second_kind_fraction": d["second_kind"].mean(axis=other).round(5).tolist(),
            "best_Q_first": d["quality_first"].max(axis=other).round(5).tolist(),
            "best_Q_second": d["quality_second"].max(axis=other).round(5).tolist(),
            "placements": summary["placements"],
            "seconds": round(wall, 2),
            "undecided": summary["counts"]["undecided"],
        }


def main():
    import matplotlib.pyplot as plt  # a script: its own process, headless Agg by default

    out = RESULTS / "mu_effect"
    out.mkdir(parents=True, exist_ok=True)
    table = {
        "machine": machine(),
        "line3_three_fingers": fractions("line3_three_fingers.json", 24),
        "case2_end_fingers": fractions("case2_end_fingers.json", 120),
    }
    (out / "mu_effect.json").write_text(json.dumps(table, indent=1) + "\n")
    fig, panels = plt.subplots(1, 2, figsize=(9, 3.6))
    for panel, key, title in zip(
        panels,
        ("line3_three_fingers", "case2_end_fingers"),
        ("three discs in a line, one finger per disc", "case 2: two end fingers"),
    ):
        t = table[key]
        panel.plot(t["mu"], t["first_kind_fraction"], "o-", ms=3, label="first kind")
        panel.plot(t["mu"], t["second_kind_fraction"], "s-", ms=3, label="second kind")
        panel.set_xlabel("mu (all contacts)")
        panel.set_title(title, fontsize=10)
        panel.grid(alpha=0.3)
    panels[0].set_ylabel("fraction of rim-angle placements")
    panels[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "mu_effect.png", dpi=110)
    print(
        json.dumps(
            {
                k: (v if isinstance(v, str) else {kk: v[kk] for kk in ("placements", "seconds")})
                for k, v in table.items()
            }
        )
    )


if __name__ == "__main__":
    main()
