"""One module or subpackage per step of the method (method notes §3–§7).

- :mod:`~adcpkit.stages.pings`: raw single pings to ensembles, heading-corrected ping by ping;
- :mod:`~adcpkit.stages.heading`: the GPS-attitude heading correction, gaps and their model;
- :mod:`~adcpkit.stages.bottomtrack`: bottom-track calibration per segment (Table 3);
- :mod:`~adcpkit.stages.watertrack`: water-track calibration (Table 4);
- :mod:`~adcpkit.stages.combine`: the estimates combined into the final A and φ;
- :mod:`~adcpkit.stages.offset`: the transducer offset from the GPS antenna;
- :mod:`~adcpkit.stages.bydepth`: A and φ per depth layer;
- :mod:`~adcpkit.stages.history`: one row per cruise, jumps between cruises.

Each stage returns result objects that hold numbers; :mod:`adcpkit.report` renders them. A stage
imports only :mod:`adcpkit.core`, :mod:`adcpkit.io` and other stages.
"""

from adcpkit._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "average_pings": "pings", "heading_correction": "heading",
    "bottomtrack_calibration": "bottomtrack", "watertrack_calibration": "watertrack",
    "combine_phases": "combine", "combine_amplitudes": "combine",
    "transducer_offset": "offset", "calibrate_by_depth": "bydepth", "calibration_history": "history",
}, submodules=("pings", "heading", "bottomtrack", "watertrack", "combine", "offset", "bydepth", "history"))
