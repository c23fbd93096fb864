"""A study's results with the statistics of thesis 5.3: curves, interactions, Wilcoxon tests."""
