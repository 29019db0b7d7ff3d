"""Alembic's environment: migrations run on the URL the console gives (db.upgrade)."""

from alembic import context

from exorehab.console.db import Base, engine_for

url = context.config.get_main_option("sqlalchemy.url")
if not url:
    raise ValueError("migrations: no database URL (run them through exorehab.console.db.upgrade)")
engine = engine_for(url)
with engine.connect() as connection:
    context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()
engine.dispose()
