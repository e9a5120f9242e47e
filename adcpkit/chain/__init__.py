"""The calibration chain as one sequence of steps, and the run folder it writes.

- :mod:`~adcpkit.chain.steps`: the steps (heading, transducer offset, water track, clock offset,
  bottom track, rotation, check), shared by the in-memory chain and the notebook stages;
- :mod:`~adcpkit.chain.final`: the final values (which estimates are combined, and how);
- :mod:`~adcpkit.chain.calibration`: :func:`calibrate`, the whole chain in memory;
- :mod:`~adcpkit.chain.workbench`: the notebook stages;
- :mod:`~adcpkit.chain.runfolder`: the run folder the stages share;
- :mod:`~adcpkit.chain.config`: the one schema of run configurations and notebook parameters;
- :mod:`~adcpkit.chain.checks`: the checks beyond the schema (notebooks, their order and
  parameters, the cruise file), all before anything runs;
- :mod:`~adcpkit.chain.runner`: batch runs of the notebook chain;
- :mod:`~adcpkit.chain.engines`: the engines that execute its notebooks (one kernel, papermill);
- :mod:`~adcpkit.chain.warm_up`: what a chain kernel imports as it starts (its notebooks' imports);
- :mod:`~adcpkit.chain.manifest`: run provenance.
"""

from adcpkit._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "calibrate": "calibration", "CalibrationResult": "calibration",
    "run_chain": "runner", "run_batch": "runner", "verify_run": "runner", "load_config": "runner",
    "validate_config": "config", "ConfigError": "config",
}, submodules=("calibration", "workbench", "config", "checks", "runner", "engines", "manifest", "steps",
               "final", "runfolder", "warm_up"))
