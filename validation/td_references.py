"""Time-domain references from rest for the tests -> validation/results/td_references.json.

The time-domain validator (:func:`hbtool.solvers.timedomain.simulate_steady_state`, its default
settings: LSODA, rtol 1e-7, periodicity 1e-3, from the static equilibrium) at the speeds the
tests check harmonic balance against, independently of any HB result:

- A-WOT at the paper's 1800 r/min: double-sided impacts of the unloaded pair;
- C-WOT at 2200, 2300 and 2430 r/min: before the rattle onset of the unloaded pair (~2279
  r/min), after it on the exact contact law, and after the sweep's switch to the smoothed
  impact law (~2400-2420 r/min at H = 64).

Each record holds the steady state's status, period multiple and the mesh metrics of both
pairs, and the file records the commit and settings that made it. The tests read it
(``tests/test_hb_references.py``); rerun this script after a change to the time-domain
solver or the model.

Usage: ``.venv/bin/python validation/td_references.py``
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hbtool.config import load_vehicle
from hbtool.driveline.metrics import window_metrics
from hbtool.eom.driveline import driveline_model
from hbtool.provenance import provenance
from hbtool.solvers.timedomain import simulate_steady_state

OUT = ROOT / "validation" / "results" / "td_references.json"
#: (clutch, condition, engine speed [r/min]) of every reference.
POINTS = (("A", "wot", 1800.0), ("C", "wot", 2200.0), ("C", "wot", 2300.0), ("C", "wot", 2430.0))
#: Time-domain settings (the validator's defaults, with its usual period budget).
SETTINGS = {"max_periods": 600, "max_period_multiple": 4}


def reference(clutch: str, condition: str, rpm: float) -> dict:
    """The time-domain steady state from rest at one speed, as a JSON-ready record."""
    model = driveline_model(load_vehicle().case(clutch, condition, rpm))
    t0 = time.perf_counter()
    r = simulate_steady_state(model.system, model.firing_omega, **SETTINGS)
    return {
        "case": f"{clutch}-{condition}",
        "rpm": rpm,
        "status": str(r.status),
        "message": r.message,
        "period_multiple": r.period_multiple,
        "periods": r.periods_simulated,
        "wall_time_s": time.perf_counter() - t0,
        "metrics": window_metrics(model.system, r),
    }


def main() -> None:
    records = []
    for clutch, condition, rpm in POINTS:
        rec = reference(clutch, condition, rpm)
        print(f"{rec['case']} {rpm:g} r/min: {rec['status']} after {rec['periods']} periods", flush=True)
        records.append(rec)
    out = {"provenance": provenance({"points": [list(p) for p in POINTS], **SETTINGS}), "references": records}
    OUT.write_text(json.dumps(out, indent=1, default=float) + "\n")


if __name__ == "__main__":
    main()
