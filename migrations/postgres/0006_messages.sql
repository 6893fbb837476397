-- Message board, notifications and the mail outbox.
-- A message belongs to a storyboard's board and may be anchored to a panel, a character and a frame;
-- a reply names its thread's first message (parent_id). Bodies are plain text. Deleting a message
-- keeps its row (deleted_at set, body and annotation cleared) so its thread stays whole.
CREATE TABLE messages (
    id TEXT PRIMARY KEY,
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    storyboard_id TEXT NOT NULL REFERENCES storyboards(id) ON DELETE CASCADE,
    panel_id TEXT REFERENCES panels(id) ON DELETE SET NULL,
    character_id TEXT REFERENCES characters(id) ON DELETE SET NULL,
    frame BIGINT,
    parent_id TEXT REFERENCES messages(id) ON DELETE CASCADE,
    author_id TEXT REFERENCES users(id) ON DELETE SET NULL,
    body TEXT NOT NULL,
    annotation TEXT NOT NULL DEFAULT '[]',
    mentions TEXT NOT NULL DEFAULT '[]',
    resolved_at TEXT,
    resolved_by TEXT,
    edited_at TEXT,
    deleted_at TEXT,
    created_at TEXT NOT NULL
);
CREATE INDEX messages_storyboard ON messages(storyboard_id, id);
CREATE INDEX messages_parent ON messages(parent_id);

-- One notification per person per message and reason (mention, reply).
CREATE TABLE notifications (
    id TEXT PRIMARY KEY,
    user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    message_id TEXT NOT NULL REFERENCES messages(id) ON DELETE CASCADE,
    reason TEXT NOT NULL,
    read_at TEXT,
    created_at TEXT NOT NULL,
    UNIQUE (user_id, message_id, reason)
);
CREATE INDEX notifications_user ON notifications(user_id, id);

-- Mail waiting to go out, and what became of it. state: queued → sent, or failed (given up).
CREATE TABLE mail_outbox (
    id TEXT PRIMARY KEY,
    project_id TEXT NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    message_id TEXT REFERENCES messages(id) ON DELETE SET NULL,
    sender_id TEXT REFERENCES users(id) ON DELETE SET NULL,
    recipient_id TEXT REFERENCES users(id) ON DELETE SET NULL,
    to_email TEXT NOT NULL,
    reason TEXT NOT NULL,
    subject TEXT NOT NULL,
    body_text TEXT NOT NULL,
    link TEXT NOT NULL,
    state TEXT NOT NULL DEFAULT 'queued',
    attempts BIGINT NOT NULL DEFAULT 0,
    last_error TEXT,
    smtp_message_id TEXT NOT NULL,
    created_at TEXT NOT NULL,
    sent_at TEXT
);
CREATE INDEX mail_outbox_project ON mail_outbox(project_id, id);
