-- Jobs: durable rows claimed by workers with a lease (see crates/ekonte-store/src/jobs.rs).
CREATE TABLE jobs (
    id TEXT PRIMARY KEY,
    project_id TEXT REFERENCES projects(id) ON DELETE CASCADE,
    kind TEXT NOT NULL,
    payload TEXT NOT NULL,
    state TEXT NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0,
    max_attempts INTEGER NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    progress_message TEXT NOT NULL DEFAULT '',
    result TEXT,
    error TEXT,
    run_after TEXT NOT NULL,
    lease_owner TEXT,
    lease_expires_at TEXT,
    created_by TEXT,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL,
    started_at TEXT,
    finished_at TEXT
);
CREATE INDEX jobs_claim ON jobs(state, run_after);
CREATE INDEX jobs_project ON jobs(project_id, id);

-- The effect of a no-op job: one row written in the same transaction that completes the job, so
-- tests can count that every job took effect exactly once.
CREATE TABLE noop_runs (
    job_id TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
    worker TEXT NOT NULL,
    created_at TEXT NOT NULL
);
CREATE INDEX noop_runs_job ON noop_runs(job_id);
