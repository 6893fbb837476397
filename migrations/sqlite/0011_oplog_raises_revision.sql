-- Logging a change raises its storyboard's revision: the store's `bump` inserts the log row at
-- the storyboard's next revision, and this trigger moves the storyboard to it, so each change is
-- one statement on SQLite instead of two (each statement is a hand-off to the connection's
-- thread). PostgreSQL does the same in one statement with a CTE and needs no trigger.
CREATE TRIGGER storyboard_ops_raise_revision AFTER INSERT ON storyboard_ops
BEGIN
    UPDATE storyboards SET revision = NEW.revision, updated_at = NEW.created_at
    WHERE id = NEW.storyboard_id;
END;
