"""The therapist console (issue 16), built in layers on the real-time runtime.

This first layer is the clinic's data: the database schema (``db``), its
migrations (``migrations/``, Alembic) and the accounts (``accounts``:
argon2-hashed passwords, roles after document 002's HELIOS profiles). The
web application, the live session and the reports come on top of it.

Where the data lives: a data directory holding ``console.sqlite`` (SQLite,
embedded, zero set-up) by default, or a PostgreSQL database given by URL.
"""
