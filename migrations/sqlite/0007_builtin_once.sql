-- One copy of the built-in library: two servers starting at once on a fresh database both try to
-- store it; the second one's insert now conflicts, and it uses the first one's.
CREATE UNIQUE INDEX motion_clips_builtin_name ON motion_clips(name) WHERE import_job = 'builtin';
