"""What a researcher reads from finished runs: reports with plots, the generated results page,
paired comparisons, the CI regression gate and tolerance sweeps. Everything here reads the runs'
result files only."""
