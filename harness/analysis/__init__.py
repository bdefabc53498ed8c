"""What a researcher reads from finished runs: reports with plots, paired comparisons, the CI
regression gate and tolerance sweeps. Everything here reads the runs' result files only."""
