"""Analysis of PVRs and policies: the temporal-entanglement probe, probe-vs-success, attention strips,
render galleries."""
