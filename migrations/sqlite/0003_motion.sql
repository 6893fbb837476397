-- The motion library: clips on the canonical body (kept as canonical BVH text) and their MDL
-- segments. `project_id` NULL marks the built-in library, which every project sees.
-- Segments belong to a library (`library_key`: 'builtin' or a project id), because their
-- eigen-coordinates are in that library's eigenspace; they are rewritten whenever it changes.
CREATE TABLE motion_clips (
    id TEXT PRIMARY KEY,
    project_id TEXT REFERENCES projects(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    content TEXT NOT NULL,
    style TEXT,
    source_file TEXT NOT NULL,
    fps REAL NOT NULL,
    frames INTEGER NOT NULL,
    bvh TEXT NOT NULL,
    import_job TEXT,
    created_at TEXT NOT NULL
);
CREATE INDEX motion_clips_project ON motion_clips(project_id);
CREATE INDEX motion_clips_job ON motion_clips(import_job);

CREATE TABLE motion_segments (
    id TEXT PRIMARY KEY,
    library_key TEXT NOT NULL,
    clip_id TEXT NOT NULL REFERENCES motion_clips(id) ON DELETE CASCADE,
    ordinal INTEGER NOT NULL,
    start_frame INTEGER NOT NULL,
    end_frame INTEGER NOT NULL,
    fps REAL NOT NULL,
    content TEXT NOT NULL,
    style TEXT,
    samples TEXT NOT NULL,
    coefficients TEXT NOT NULL
);
CREATE INDEX motion_segments_library ON motion_segments(library_key, id);
CREATE INDEX motion_segments_clip ON motion_segments(clip_id);
