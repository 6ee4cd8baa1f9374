"""Run folders: safe files (nothing read from a folder executes code), policy paths, the shipped
agents, provenance records and the one-line error of the agents layer."""
