-- Jobs about a storyboard (estimating one of its figures, generating its motion) name it, so its
-- live channel can push their progress.
ALTER TABLE jobs ADD COLUMN storyboard_id TEXT;
CREATE INDEX jobs_storyboard ON jobs(storyboard_id, updated_at);
