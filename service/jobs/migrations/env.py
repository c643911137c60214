"""Alembic's environment: the migrations run on the connection service.jobs.database hands
over (config.attributes["connection"]), in its transaction."""

from alembic import context

from service.jobs.tables import metadata

connection = context.config.attributes["connection"]
context.configure(connection=connection, target_metadata=metadata, render_as_batch=True)
with context.begin_transaction():
    context.run_migrations()
