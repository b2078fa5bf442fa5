"""The instruments layer: the analysis of probe samples and snapshots against the flume's laws
(reference), uniform-flow diagnostics, the metric registry, the report and the figures."""
