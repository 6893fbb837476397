-- Variation models: the aligned mean motion and spread of several performances of one action from
-- a project's motion library (built-in or uploaded clips), by name per project. Timeline clips use
-- one through motion_ref = 'variation:<id>' with their variation_seed and variation_amount.
-- clip_ids, sigmas and spread are JSON lists; data is the whole model (JSON).
CREATE TABLE motion_variations (
    id TEXT PRIMARY KEY,
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    content TEXT NOT NULL,
    clip_ids TEXT NOT NULL,
    medoid_clip_id TEXT NOT NULL,
    fps REAL NOT NULL,
    frames INTEGER NOT NULL,
    sigmas TEXT NOT NULL,
    spread TEXT NOT NULL,
    data TEXT NOT NULL,
    created_at TEXT NOT NULL,
    UNIQUE (project_id, name)
);
