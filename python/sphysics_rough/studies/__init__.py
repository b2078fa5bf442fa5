"""The studies layer: the study engine (engine: jobs, executors, resumable studies) and the
studies built on it: parameter sweeps (sweep) and their round-off ensembles (ensembles),
calibration (calibrate), the speed/accuracy trade-off (tradeoff) and the stability edges
(stability)."""
