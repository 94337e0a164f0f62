"""accept22: calibrate on 5 master pairs from accept22_gen (a beam-bias station), then measure work pieces
with and without the station file; JSON lines on stdout."""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import accept22_gen as g

from metrology.foundation.profile import default_profile
from metrology.measure import measure_pair
from metrology.station import calibrate_station

D = Path(
    "/tmp/acc22st" + ("_nobias" if "nobias" in sys.argv else "") + ("_p02" if "prior02" in sys.argv else "")
)
D.mkdir(exist_ok=True)
view = float(sys.argv[1]) if len(sys.argv) > 1 else 200.0
BIAS = (3.0, 8.0) if "nobias" not in sys.argv else (0.0, 0.0)
prof = __import__("dataclasses").replace(
    default_profile(), form_prior_mm=0.02 if "prior02" in sys.argv else 0.0
)
pairs = []
for k in range(5):
    a, b, vp, t = g.make(g.Spec(view, 0.0, 0.0, bias_um=BIAS, phi_c_rad=0.7), 9100 + k)
    g.write(D / f"m{k}_i.xyz", a)
    g.write(D / f"m{k}_o.xyz", b)
    pairs.append((str(D / f"m{k}_i.xyz"), str(D / f"m{k}_o.xyz")))
res = calibrate_station(
    pairs, "/work/main/samples/master_certificate.toml", profile=prof, output_name=str(D / "station.toml")
)
(D / "station.toml").write_text(res.text) if hasattr(res, "text") else None
print("station:", [a for a in dir(res) if not a.startswith("_")], file=sys.stderr)
rng = np.random.default_rng(9)
for k in range(0 if "calonly" in sys.argv else 6):
    d_a, th = rng.uniform(0, 0.1), rng.uniform(0, 0.08)
    a, b, vp, t = g.make(g.Spec(view, d_a, th, bias_um=BIAS, phi_c_rad=0.7), 9200 + k)
    fi, fo = D / "w_i.xyz", D / "w_o.xyz"
    g.write(fi, a)
    g.write(fo, b)
    for st in (None, res):
        m = measure_pair(
            str(fi), str(fo), seed=0, profile=prof, station=getattr(res, "calibration", st) if st else None
        )
        p = m.pose
        doc = m.document
        print(
            json.dumps(
                dict(
                    view=view,
                    station=st is not None,
                    truth=t,
                    est=[p.d_a_mm, p.theta_deg, p.d_b_mm],
                    sig=[p.sigma_d_a_mm, p.sigma_theta_deg, p.sigma_d_b_mm],
                    r=[doc["inner"]["radius_mm"], doc["outer"]["radius_mm"]],
                    sr=[doc["inner"]["sigma"].get("radius_mm"), doc["outer"]["sigma"].get("radius_mm")],
                    warn=doc["quality"].get("warnings"),
                )
            ),
            flush=True,
        )
