//! How far each panel has come, derived from what is stored (nothing here is set by hand):
//!
//! - `drawing`: at least one figure on the panel has strokes;
//! - `pose`: every figure with strokes has an estimated pose (and there is at least one);
//! - `motion`: motion was generated for the panel itself, or for its whole storyboard after the
//!   panel was made;
//! - `model`: the panel's figures each belong to a character of the project with body
//!   proportions, which every stored character has; so it holds when the panel has a figure.
//!
//! The panel's status (name, colour, flags) comes from the project's statuses.

use crate::models::{Panel, Status};
use crate::{Result, Store};
use serde::Serialize;
use utoipa::ToSchema;

/// One panel's pipeline state.
#[derive(Clone, Debug, Default, Serialize, ToSchema, PartialEq, Eq)]
pub struct PipelineState {
    pub drawing: bool,
    pub pose: bool,
    pub motion: bool,
    pub model: bool,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct PanelProgress {
    pub panel_id: String,
    pub status: Option<Status>,
    #[serde(flatten)]
    pub pipeline: PipelineState,
    /// Figures on the panel, with strokes, with a pose.
    pub figures: i64,
    pub figures_drawn: i64,
    pub figures_posed: i64,
}

/// How many panels are in one status.
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct StatusCount {
    pub status_id: String,
    pub name: String,
    pub color: String,
    pub sort_order: i64,
    pub is_done: bool,
    pub count: i64,
}

/// A storyboard's progress at a glance: counts per status (every status of the project, in order,
/// zero counts included, so a bar can be drawn from it) and per pipeline step.
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct StoryboardProgress {
    pub storyboard_id: String,
    pub panels: i64,
    pub statuses: Vec<StatusCount>,
    /// Panels whose status was removed.
    pub without_status: i64,
    pub drawing: i64,
    pub pose: i64,
    pub motion: i64,
    pub model: i64,
    /// Panels in a done status, over all panels (0 when there are none).
    pub done_fraction: f64,
}

impl Store {
    async fn pipeline_of(
        &self,
        panel: &Panel,
        board_motion_at: Option<&str>,
    ) -> Result<(PipelineState, i64, i64, i64)> {
        let figures = self.list_figures(&panel.id).await?;
        let drawn: Vec<_> = figures
            .iter()
            .filter(|f| f.strokes.as_array().is_some_and(|a| !a.is_empty()))
            .collect();
        let posed = drawn.iter().filter(|f| f.pose.is_some()).count() as i64;
        let own_motion: Option<i64> = sqlx::query_scalar(
            "SELECT 1 FROM generated_motions WHERE storyboard_id = $1 AND panel_id = $2",
        )
        .bind(&panel.storyboard_id)
        .bind(&panel.id)
        .fetch_optional(&mut *self.conn().await?)
        .await?;
        let motion = own_motion.is_some()
            || board_motion_at.is_some_and(|at| panel.created_at.as_str() <= at);
        Ok((
            PipelineState {
                drawing: !drawn.is_empty(),
                pose: !drawn.is_empty() && posed == drawn.len() as i64,
                motion,
                model: !figures.is_empty(),
            },
            figures.len() as i64,
            drawn.len() as i64,
            posed,
        ))
    }

    async fn board_motion_at(&self, storyboard_id: &str) -> Result<Option<String>> {
        Ok(sqlx::query_scalar(
            "SELECT created_at FROM generated_motions WHERE storyboard_id = $1 AND panel_id = ''",
        )
        .bind(storyboard_id)
        .fetch_optional(&mut *self.conn().await?)
        .await?)
    }

    pub async fn panel_progress(&self, panel_id: &str) -> Result<PanelProgress> {
        let panel = self.panel(panel_id).await?;
        let at = self.board_motion_at(&panel.storyboard_id).await?;
        let (pipeline, figures, figures_drawn, figures_posed) =
            self.pipeline_of(&panel, at.as_deref()).await?;
        let status = match &panel.status_id {
            Some(s) => Some(self.status(s).await?),
            None => None,
        };
        Ok(PanelProgress {
            panel_id: panel.id,
            status,
            pipeline,
            figures,
            figures_drawn,
            figures_posed,
        })
    }

    pub async fn storyboard_progress(&self, storyboard_id: &str) -> Result<StoryboardProgress> {
        let sb = self.storyboard(storyboard_id).await?;
        let panels = self.all_panels(storyboard_id).await?;
        let at = self.board_motion_at(storyboard_id).await?;
        let mut statuses: Vec<StatusCount> = self
            .list_statuses(&sb.project_id)
            .await?
            .into_iter()
            .map(|s| StatusCount {
                status_id: s.id,
                name: s.name,
                color: s.color,
                sort_order: s.sort_order,
                is_done: s.is_done,
                count: 0,
            })
            .collect();
        let mut out = StoryboardProgress {
            storyboard_id: sb.id,
            panels: panels.len() as i64,
            statuses: Vec::new(),
            without_status: 0,
            drawing: 0,
            pose: 0,
            motion: 0,
            model: 0,
            done_fraction: 0.0,
        };
        for p in &panels {
            match statuses
                .iter_mut()
                .find(|s| Some(&s.status_id) == p.status_id.as_ref())
            {
                Some(s) => s.count += 1,
                None => out.without_status += 1,
            }
            let (state, ..) = self.pipeline_of(p, at.as_deref()).await?;
            out.drawing += state.drawing as i64;
            out.pose += state.pose as i64;
            out.motion += state.motion as i64;
            out.model += state.model as i64;
        }
        let done: i64 = statuses.iter().filter(|s| s.is_done).map(|s| s.count).sum();
        if out.panels > 0 {
            out.done_fraction = done as f64 / out.panels as f64;
        }
        out.statuses = statuses;
        Ok(out)
    }
}
