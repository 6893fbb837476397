-- The storyboard operation log: every change to a storyboard, in server order, one row per
-- revision, written in the same transaction as the change. Clients that reconnect read what they
-- missed from here; `client_id`/`op_id` make a re-sent operation recognisable (it is answered
-- with its first acknowledgement instead of being applied twice).
CREATE TABLE storyboard_ops (
    storyboard_id TEXT NOT NULL REFERENCES storyboards(id) ON DELETE CASCADE,
    revision BIGINT NOT NULL,
    client_id TEXT,
    op_id TEXT,
    user_id TEXT,
    event TEXT NOT NULL,
    created_at TEXT NOT NULL,
    PRIMARY KEY (storyboard_id, revision)
);
CREATE UNIQUE INDEX storyboard_ops_client ON storyboard_ops(storyboard_id, client_id, op_id);
