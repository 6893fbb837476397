-- Generated motion: the latest result for a storyboard (panel_id '') or for one panel, written by
-- the motion.generate job that made it (one row per target, replaced on regeneration).
CREATE TABLE generated_motions (
    id TEXT PRIMARY KEY,
    storyboard_id TEXT NOT NULL REFERENCES storyboards(id) ON DELETE CASCADE,
    panel_id TEXT NOT NULL,
    job_id TEXT NOT NULL,
    revision BIGINT NOT NULL,
    frames BIGINT NOT NULL,
    fps DOUBLE PRECISION NOT NULL,
    data TEXT NOT NULL,
    created_at TEXT NOT NULL,
    UNIQUE (storyboard_id, panel_id)
);
