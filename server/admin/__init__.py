"""The researcher dashboard: accounts, study design, watching, results and export."""
