-- Stroke-level figure edits (`figure.stroke_add` / `figure.stroke_remove` on the live channel):
-- the ids of strokes removed from a figure. A removal is remembered even when the stroke has not
-- arrived yet, so an add of that id arriving later stays removed: adds and removes commute.
CREATE TABLE figure_stroke_tombstones (
    panel_id TEXT NOT NULL REFERENCES panels(id) ON DELETE CASCADE,
    character_id TEXT NOT NULL REFERENCES characters(id) ON DELETE CASCADE,
    stroke_id TEXT NOT NULL,
    created_at TEXT NOT NULL,
    PRIMARY KEY (panel_id, character_id, stroke_id)
);
