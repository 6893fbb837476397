//! Persistence for ekonte: one storage API over SQLite and PostgreSQL, migrations, job queue.
