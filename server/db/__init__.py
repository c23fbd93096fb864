"""The database: tables, the engine and its thread, and the Alembic migrations run from Python."""
