"""A study's data out of the database: tidy CSV and JSON tables, one zip."""
