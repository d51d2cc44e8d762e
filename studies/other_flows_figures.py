"""The figures of docs/results.md, "Other flows", from the committed study data: the silo's Beverloo
plot (docs/data/silo/beverloo.json, studies/silo_beverloo.py), the incline's Bagnold profiles and
mu(I) (docs/data/incline/incline.json, studies/incline_study.py), and the angles where its layers
stop and start (docs/data/incline/hstop.json, studies/incline_hstop.py).

    python studies/other_flows_figures.py --out docs/figures/other_flows
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# the drum's linear law on the quick drum (docs/results.md section 8: mu_1 = 0.312, b 0.42-0.64 over
# I = 0.04-0.19; the middle value drawn) and da Cruz et al.'s 2D disks in plane shear (Phys. Rev. E
# 72, 021309, 2005: mu = 0.22 + 1.00 I, as docs/results.md section 8 quotes them)
DRUM_LAW = ("quick drum (contact stress): $0.31 + 0.53\\,I$", 0.312, 0.53, (0.04, 0.19))
DA_CRUZ = ("da Cruz et al. 2005, 2D disks: $0.22 + 1.00\\,I$", 0.22, 1.00, (0.0, 0.3))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--data", type=Path, default=ROOT / "docs" / "data")
    a = ap.parse_args(argv)
    from drumflow.plots.flow_laws import fig_bagnold_profiles, fig_beverloo, fig_mu_of_I, fig_stop_start
    from drumflow.plots.style import style
    from drumflow.stats.flow_laws import fit_bagnold, fit_beverloo

    a.out.mkdir(parents=True, exist_ok=True)
    written = []
    with style():
        bev = a.data / "silo" / "beverloo.json"
        if bev.exists():
            data = json.loads(bev.read_text())
            f = data["fit"]
            fit = fit_beverloo(f["outlets_d"], f["q"], f["q_error"])
            from importlib.util import module_from_spec, spec_from_file_location

            spec = spec_from_file_location("silo_beverloo", ROOT / "studies" / "silo_beverloo.py")
            mod = module_from_spec(spec)
            spec.loader.exec_module(mod)
            left = [r for r in data["runs"] if r["outlet_d"] not in f["outlets_d"]]
            fig = fig_beverloo(f["outlets_d"], f["q"], f["q_error"], fit, [r["outlet_d"] for r in left],
                               [mod.scaled_discharge(r)[0] for r in left])
            fig.savefig(a.out / "beverloo.png", dpi=150)
            written.append("beverloo.png")
        inc = a.data / "incline" / "incline.json"
        if inc.exists():
            data = json.loads(inc.read_text())
            steady = sorted((r for r in data["runs"] if r["state"] == "steady" and r["thickness_d"] >= 10),
                            key=lambda r: (r["count"], r["angle_deg"]))
            prof = []
            for r in steady:
                p = r["profile"]
                z, vx = np.asarray(p["z_d"]), np.asarray(p["vx"])
                fit = fit_bagnold(z, vx, r["surface_d"], z_min=2.0)
                prof.append((f"{r['angle_deg']:g} deg, h = {r['thickness_d']:.0f} d", z, vx, r["surface_d"], fit))
            if prof:
                fig_bagnold_profiles(prof).savefig(a.out / "bagnold_profiles.png", dpi=150)
                written.append("bagnold_profiles.png")
            hs = a.data / "incline" / "hstop.json"
            if hs.exists():
                stop = [(b["thickness_d"], b["stops_at_deg"], b["flows_at_deg"])
                        for b in json.loads(hs.read_text())["h_stop"]]
                start = []
                for count in sorted({r["count"] for r in data["runs"]}):
                    rs = [r for r in data["runs"] if r["count"] == count]
                    stays = [r["angle_deg"] for r in rs if r["state"] == "stopped"]
                    goes = [r["angle_deg"] for r in rs if r["state"] != "stopped"]
                    start.append((float(np.median([r["thickness_d"] for r in rs])), max(stays, default=None),
                                  min(goes, default=None)))
                fig_stop_start(stop, start).savefig(a.out / "stop_start.png", dpi=150)
                written.append("stop_start.png")
            m = data.get("mu_of_I") or {}
            if m:
                fig_mu_of_I(m["I"], m["mu"], (m["mu_1"], m["b"]), (DRUM_LAW, DA_CRUZ)).savefig(
                    a.out / "mu_of_I.png", dpi=150)
                written.append("mu_of_I.png")
    print("wrote", ", ".join(written) or "nothing", "into", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
