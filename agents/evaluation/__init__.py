"""Evaluation: episodes on the fixed evaluation terrains, statistics (intervals over terrains and
seeds), the non-causal bound, engineers' output files and the design model of model-based laws."""
