"""The benchmark: controller suites on the evaluation terrains, the yardsticks, aggregation over
training seeds, the generalisation grid and the report generated from result files."""
