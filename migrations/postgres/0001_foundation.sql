-- Foundation: accounts, projects, storyboards, panels, figures, timelines, statuses.
-- Ids are UUID v7 text (time-ordered), timestamps RFC 3339 UTC text, flags 0/1 BIGINT, JSON as text:
-- the same shapes as the SQLite schema, so one storage API serves both.

CREATE TABLE users (
    id TEXT PRIMARY KEY,
    email TEXT NOT NULL UNIQUE,
    name TEXT NOT NULL,
    password_hash TEXT NOT NULL,
    mail_pref TEXT NOT NULL DEFAULT 'each',
    created_at TEXT NOT NULL
);

CREATE TABLE sessions (
    token_hash TEXT PRIMARY KEY,
    user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    csrf_token TEXT NOT NULL,
    created_at TEXT NOT NULL,
    expires_at TEXT NOT NULL
);
CREATE INDEX sessions_user ON sessions(user_id);

CREATE TABLE api_tokens (
    id TEXT PRIMARY KEY,
    user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    token_hash TEXT NOT NULL UNIQUE,
    scope TEXT NOT NULL,
    projects TEXT NOT NULL,
    created_at TEXT NOT NULL,
    last_used_at TEXT,
    revoked_at TEXT
);
CREATE INDEX api_tokens_user ON api_tokens(user_id);

CREATE TABLE projects (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    fps BIGINT NOT NULL,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL
);

CREATE TABLE memberships (
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    role TEXT NOT NULL,
    created_at TEXT NOT NULL,
    PRIMARY KEY (project_id, user_id)
);
CREATE INDEX memberships_user ON memberships(user_id);

CREATE TABLE characters (
    id TEXT PRIMARY KEY,
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    color TEXT NOT NULL,
    proportions TEXT NOT NULL,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL
);
CREATE INDEX characters_project ON characters(project_id);

CREATE TABLE statuses (
    id TEXT PRIMARY KEY,
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    color TEXT NOT NULL,
    is_default BIGINT NOT NULL DEFAULT 0,
    is_wip BIGINT NOT NULL DEFAULT 0,
    is_feedback BIGINT NOT NULL DEFAULT 0,
    is_retake BIGINT NOT NULL DEFAULT 0,
    is_done BIGINT NOT NULL DEFAULT 0,
    sort_order BIGINT NOT NULL,
    UNIQUE (project_id, name)
);

CREATE TABLE storyboards (
    id TEXT PRIMARY KEY,
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    title TEXT NOT NULL,
    revision BIGINT NOT NULL DEFAULT 0,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL
);
CREATE INDEX storyboards_project ON storyboards(project_id);

CREATE TABLE panels (
    id TEXT PRIMARY KEY,
    storyboard_id TEXT NOT NULL REFERENCES storyboards(id) ON DELETE CASCADE,
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    position TEXT COLLATE "C" NOT NULL,
    duration_frames BIGINT NOT NULL,
    dialogue TEXT NOT NULL DEFAULT '',
    action TEXT NOT NULL DEFAULT '',
    notes TEXT NOT NULL DEFAULT '',
    camera TEXT NOT NULL,
    status_id TEXT REFERENCES statuses(id) ON DELETE SET NULL,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL,
    UNIQUE (storyboard_id, position)
);

CREATE TABLE figures (
    id TEXT PRIMARY KEY,
    panel_id TEXT NOT NULL REFERENCES panels(id) ON DELETE CASCADE,
    character_id TEXT NOT NULL REFERENCES characters(id) ON DELETE CASCADE,
    strokes TEXT NOT NULL,
    pose TEXT,
    alternatives TEXT NOT NULL DEFAULT '[]',
    chosen BIGINT NOT NULL DEFAULT 0,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL,
    UNIQUE (panel_id, character_id)
);

CREATE TABLE timeline_clips (
    id TEXT PRIMARY KEY,
    panel_id TEXT NOT NULL REFERENCES panels(id) ON DELETE CASCADE,
    character_id TEXT NOT NULL REFERENCES characters(id) ON DELETE CASCADE,
    start_frame BIGINT NOT NULL,
    end_frame BIGINT NOT NULL,
    speed DOUBLE PRECISION NOT NULL,
    motion_ref TEXT,
    variation_seed BIGINT,
    variation_amount DOUBLE PRECISION NOT NULL DEFAULT 0,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL
);
CREATE INDEX timeline_clips_panel ON timeline_clips(panel_id);

CREATE TABLE status_history (
    id TEXT PRIMARY KEY,
    panel_id TEXT NOT NULL REFERENCES panels(id) ON DELETE CASCADE,
    from_status_id TEXT,
    to_status_id TEXT,
    user_id TEXT REFERENCES users(id) ON DELETE SET NULL,
    comment TEXT NOT NULL DEFAULT '',
    created_at TEXT NOT NULL
);
CREATE INDEX status_history_panel ON status_history(panel_id);
