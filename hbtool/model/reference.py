"""Published results of the paper (Yoon & Singh 2013) that hbtool is validated against.

``TABLE4``: spec section 8, the paper's Table 4 — peak-to-peak relative acceleration of the
engaged and unloaded gear pairs [m/s^2] and the impact type of the unloaded pair, per
(clutch, condition) at WOT 1800 r/min and coast 3000 r/min.
"""

from __future__ import annotations

from types import MappingProxyType

TABLE4 = MappingProxyType(
    {
        ("A", "wot"): (769.5, 4845.0, "double-sided"),
        ("B", "wot"): (3.9, 0.6, "none"),
        ("C", "wot"): (3.7, 0.5, "none"),
        ("A", "coast"): (1052.2, 5687.1, "double-sided"),
        ("B", "coast"): (808.5, 3961.1, "single-sided"),
        ("C", "coast"): (4.7, 0.7, "none"),
    }
)
TABLE4_CASES = tuple(TABLE4)
