//! The persisted motion library: clips (canonical BVH text), their segments per library, and an
//! in-memory cache of built [`Library`]s for estimation and generation.
//!
//! A project's library is the built-in clips plus the project's own uploads, in one eigenspace.
//! Segments are stored per library (`'builtin'` or the project id) and rewritten whenever that
//! library is rebuilt, so the eigen-coordinates served for plotting are the ones in use.

use crate::{new_id, now, Page, Result, Store, StoreError};
use ekonte_motion::clip::{Clip, Label};
use ekonte_motion::library::Library;
use serde::Serialize;
use sqlx::any::AnyRow;
use sqlx::Row;
use std::collections::HashMap;
use std::sync::{Arc, RwLock};
use utoipa::ToSchema;

/// The key under which the built-in library's segments are stored.
pub const BUILTIN: &str = "builtin";

/// The seed of the built-in library: fixed, so every server generates the same motions.
pub const BUILTIN_SEED: u64 = 1;

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct MotionClip {
    pub id: String,
    /// None for the built-in library.
    pub project_id: Option<String>,
    pub name: String,
    /// What the clip shows ("walk", "bow", …).
    pub content: String,
    pub style: Option<String>,
    pub source_file: String,
    pub fps: f64,
    pub frames: i64,
    pub created_at: String,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct MotionSegment {
    pub id: String,
    pub clip_id: String,
    /// Which library's eigenspace the samples are in: `builtin` or a project id.
    pub library: String,
    pub start_frame: i64,
    /// Exclusive.
    pub end_frame: i64,
    pub fps: f64,
    pub content: String,
    pub style: Option<String>,
}

/// A segment's eigen-curve, for plotting.
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct SegmentCurve {
    #[serde(flatten)]
    pub segment: MotionSegment,
    /// g_t for each frame of the segment (k numbers each).
    pub samples: Vec<Vec<f64>>,
    /// Per eigen-coordinate, (a, b, c) of a + bτ + cτ² over τ ∈ [0, 1].
    pub coefficients: Vec<[f64; 3]>,
}

const CLIP_COLUMNS: &str =
    "id, project_id, name, content, style, source_file, fps, frames, created_at";
const SEGMENT_COLUMNS: &str =
    "id, clip_id, library_key, start_frame, end_frame, fps, content, style";

fn clip_from_row(row: &AnyRow) -> Result<MotionClip> {
    Ok(MotionClip {
        id: row.try_get("id")?,
        project_id: row.try_get("project_id")?,
        name: row.try_get("name")?,
        content: row.try_get("content")?,
        style: row.try_get("style")?,
        source_file: row.try_get("source_file")?,
        fps: row.try_get("fps")?,
        frames: row.try_get("frames")?,
        created_at: row.try_get("created_at")?,
    })
}

fn segment_from_row(row: &AnyRow) -> Result<MotionSegment> {
    Ok(MotionSegment {
        id: row.try_get("id")?,
        clip_id: row.try_get("clip_id")?,
        library: row.try_get("library_key")?,
        start_frame: row.try_get("start_frame")?,
        end_frame: row.try_get("end_frame")?,
        fps: row.try_get("fps")?,
        content: row.try_get("content")?,
        style: row.try_get("style")?,
    })
}

/// The canonical BVH text a clip is kept as.
fn clip_text(clip: &Clip) -> String {
    ekonte_motion::retarget::clip_to_bvh(clip).to_bvh_string()
}

/// A clip read back from its stored text, with its stored name and label.
fn clip_from_text(text: &str, name: &str, label: Label) -> Result<Clip> {
    let (mut clip, _) = ekonte_motion::retarget::import_bvh_text(text, &format!("{name}.bvh"))
        .map_err(|e| StoreError::Corrupt(format!("stored clip {name}: {e}")))?;
    clip.name = name.to_string();
    clip.label = label;
    Ok(clip)
}

impl Store {
    /// Stores the clips one import job made, replacing any it stored before (so a job that runs
    /// again after a crash does not duplicate them). `project_id` None stores built-in clips.
    pub async fn replace_import(
        &self,
        project_id: Option<&str>,
        job_id: &str,
        clips: &[(String, Clip)],
    ) -> Result<Vec<MotionClip>> {
        let mut tx = self.begin_write().await?;
        sqlx::query("DELETE FROM motion_clips WHERE import_job = $1")
            .bind(job_id)
            .execute(&mut *tx)
            .await?;
        let mut ids = Vec::new();
        for (source, clip) in clips {
            let id = new_id();
            sqlx::query(
                "INSERT INTO motion_clips (id, project_id, name, content, style, source_file, fps, frames, bvh, import_job, created_at) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11)",
            )
            .bind(&id)
            .bind(project_id)
            .bind(&clip.name)
            .bind(&clip.label.content)
            .bind(&clip.label.style)
            .bind(source)
            .bind(clip.fps)
            .bind(clip.poses.len() as i64)
            .bind(clip_text(clip))
            .bind(job_id)
            .bind(now())
            .execute(&mut *tx)
            .await
            .map_err(crate::error::on_unique("the built-in library is being stored by another server"))?;
            ids.push(id);
        }
        tx.commit().await?;
        let mut out = Vec::new();
        for id in ids {
            out.push(self.motion_clip(&id).await?);
        }
        Ok(out)
    }

    pub async fn motion_clip(&self, id: &str) -> Result<MotionClip> {
        let row = sqlx::query(&format!(
            "SELECT {CLIP_COLUMNS} FROM motion_clips WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("motion clip"))?;
        clip_from_row(&row)
    }

    /// The clip's motion itself.
    pub async fn motion_clip_data(&self, id: &str) -> Result<Clip> {
        let row = sqlx::query(&format!(
            "SELECT {CLIP_COLUMNS}, bvh FROM motion_clips WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("motion clip"))?;
        let meta = clip_from_row(&row)?;
        let text: String = row.try_get("bvh")?;
        clip_from_text(
            &text,
            &meta.name,
            Label {
                content: meta.content,
                style: meta.style,
            },
        )
    }

    /// The clips a project sees: the built-in ones and its own.
    pub async fn list_motion_clips(
        &self,
        project_id: &str,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<MotionClip>> {
        self.keyset_page(
            &format!(
            "SELECT {CLIP_COLUMNS} FROM motion_clips WHERE (project_id IS NULL OR project_id = $1) AND id > $2 ORDER BY id LIMIT $3"
        ),
            project_id,
            after,
            limit,
            clip_from_row,
            |c| c.id.clone(),
        )
        .await
    }

    pub async fn delete_motion_clip(&self, id: &str) -> Result<()> {
        sqlx::query("DELETE FROM motion_clips WHERE id = $1")
            .bind(id)
            .execute(&mut *self.conn().await?)
            .await?;
        Ok(())
    }

    /// How many built-in clips are stored.
    pub async fn builtin_clip_count(&self) -> Result<i64> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM motion_clips WHERE project_id IS NULL")
                .fetch_one(&mut *self.conn().await?)
                .await?,
        )
    }

    /// The library key a project's motion uses: its own when it has uploads, else the built-in one.
    pub async fn library_key(&self, project_id: &str) -> Result<String> {
        let own: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM motion_clips WHERE project_id = $1")
                .bind(project_id)
                .fetch_one(&mut *self.conn().await?)
                .await?;
        Ok(if own > 0 {
            project_id.to_string()
        } else {
            BUILTIN.to_string()
        })
    }

    /// A version stamp of a library's clips: changes whenever a clip is added or removed.
    async fn library_stamp(&self, key: &str) -> Result<String> {
        let project = if key == BUILTIN { "" } else { key };
        let row = sqlx::query(
            "SELECT COUNT(*) AS n, COALESCE(MAX(id), '') AS last FROM motion_clips WHERE project_id IS NULL OR project_id = $1",
        )
        .bind(project)
        .fetch_one(&mut *self.conn().await?)
        .await?;
        let n: i64 = row.try_get("n")?;
        let last: String = row.try_get("last")?;
        Ok(format!("{n}:{last}"))
    }

    /// Every clip of a library, with the database id of each, in a stable order.
    async fn library_clips(&self, key: &str) -> Result<Vec<(String, Clip)>> {
        let project = if key == BUILTIN { "" } else { key };
        let rows = sqlx::query(&format!(
            "SELECT {CLIP_COLUMNS}, bvh FROM motion_clips WHERE project_id IS NULL OR project_id = $1 ORDER BY id"
        ))
        .bind(project)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        let mut out = Vec::new();
        for row in &rows {
            let meta = clip_from_row(row)?;
            let text: String = row.try_get("bvh")?;
            let clip = clip_from_text(
                &text,
                &meta.name,
                Label {
                    content: meta.content,
                    style: meta.style,
                },
            )?;
            out.push((meta.id, clip));
        }
        Ok(out)
    }

    /// Rewrites a library's segments from a freshly built library.
    async fn store_segments(
        &self,
        key: &str,
        clip_ids: &[String],
        library: &Library,
    ) -> Result<()> {
        let mut tx = self.begin_write().await?;
        sqlx::query("DELETE FROM motion_segments WHERE library_key = $1")
            .bind(key)
            .execute(&mut *tx)
            .await?;
        for (i, seg) in library.segments.iter().enumerate() {
            let Some(clip_id) = clip_ids.get(seg.clip) else {
                continue;
            };
            sqlx::query(
                "INSERT INTO motion_segments (id, library_key, clip_id, ordinal, start_frame, end_frame, fps, content, style, samples, coefficients) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11)",
            )
            .bind(new_id())
            .bind(key)
            .bind(clip_id)
            .bind(i as i64)
            .bind(seg.start as i64)
            .bind(seg.end as i64)
            .bind(seg.fps)
            .bind(&seg.label.content)
            .bind(&seg.label.style)
            .bind(crate::models::to_json(&seg.samples))
            .bind(crate::models::to_json(&seg.coefficients))
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// A library's segments, optionally of one clip.
    pub async fn list_segments(
        &self,
        key: &str,
        clip_id: Option<&str>,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<MotionSegment>> {
        self.keyset_page_filtered(
            &format!(
                "SELECT {SEGMENT_COLUMNS} FROM motion_segments WHERE library_key = $1 AND id > $2 \
                 AND ($3 = '' OR clip_id = $3) ORDER BY id LIMIT $4"
            ),
            key,
            after,
            &[clip_id],
            limit,
            segment_from_row,
            |s| s.id.clone(),
        )
        .await
    }

    pub async fn segment_curve(&self, id: &str) -> Result<SegmentCurve> {
        let row = sqlx::query(&format!(
            "SELECT {SEGMENT_COLUMNS}, samples, coefficients FROM motion_segments WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("segment"))?;
        let samples: String = row.try_get("samples")?;
        let coefficients: String = row.try_get("coefficients")?;
        Ok(SegmentCurve {
            segment: segment_from_row(&row)?,
            samples: crate::models::from_json(&samples)?,
            coefficients: crate::models::from_json(&coefficients)?,
        })
    }
}

/// Built libraries by key, rebuilt when their clips change. Shared by the server and workers of
/// one process; building is CPU work and runs off the async threads.
/// Everything built from one library: the library itself, the in-betweening index over its clips
/// and the pose estimator whose prior is its poses.
pub struct MotionKit {
    pub library: Library,
    pub index: ekonte_motion::inbetween::MotionIndex,
    pub estimator: ekonte_pose::Estimator,
}

/// Every second frame of the library is enough for the pose prior (poses 1/15 s apart at 30 fps).
const PRIOR_STRIDE: usize = 2;

/// Runs a library's build on a thread pool of its own: half the machine's cores, at least one.
///
/// The build is parallel work, and so are the estimator's readings. On rayon's one pool a
/// worker takes the build's queued work before a pose estimate's, and an estimate waited for
/// most of a build: with the built-in library rebuilding over and over on two cores, one
/// estimate in twenty took 236 ms or more, against 19 ms with nothing else running (`cargo bench
/// -p ekonte-store --bench rebuild`). On a pool of its own the build takes longer, and the
/// estimates share the machine with it: 25 ms. Without threads to spare (the pool cannot start)
/// the build runs where it is called.
pub fn on_build_pool<R: Send>(build: impl FnOnce() -> R + Send) -> R {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    let pool = POOL.get_or_init(|| {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        rayon::ThreadPoolBuilder::new()
            .num_threads((cores / 2).max(1))
            .thread_name(|i| format!("{BUILD_THREAD}-{i}"))
            .build()
            .ok()
    });
    match pool {
        Some(pool) => pool.install(build),
        None => build(),
    }
}

/// The name of [`on_build_pool`]'s threads, before each one's number.
pub const BUILD_THREAD: &str = "ekonte-library-build";

impl MotionKit {
    /// Builds the library of these clips, then [`MotionKit::build`] (CPU work: call off the async
    /// threads, on [`on_build_pool`] in a server).
    pub fn of_clips(clips: Vec<Clip>) -> Result<MotionKit> {
        let library = Library::from_clips(clips, Default::default(), &Default::default())
            .map_err(|e| StoreError::Invalid(format!("cannot build the motion library: {e}")))?;
        MotionKit::build(library)
    }

    /// Builds the index and the estimator for a library (CPU work: call off the async threads).
    pub fn build(library: Library) -> Result<MotionKit> {
        let index = ekonte_motion::inbetween::MotionIndex::from_library(&library);
        let prior = ekonte_pose::PosePrior::from_clips(&library.clips, PRIOR_STRIDE)
            .map_err(|e| StoreError::Invalid(format!("cannot build the pose prior: {e}")))?;
        Ok(MotionKit {
            library,
            index,
            estimator: ekonte_pose::Estimator::new(prior),
        })
    }
}

/// Built kits by library key, each with the stamp of the clips it was built from.
type Built = HashMap<String, (String, Arc<MotionKit>)>;

#[derive(Clone, Default)]
pub struct LibraryCache {
    built: Arc<RwLock<Built>>,
    /// Serialises rebuilds so concurrent requests do not build the same library twice.
    building: Arc<tokio::sync::Mutex<()>>,
}

impl LibraryCache {
    /// The kit a project's motion uses (built-in library plus its own clips).
    pub async fn for_project(&self, store: &Store, project_id: &str) -> Result<Arc<MotionKit>> {
        let key = store.library_key(project_id).await?;
        self.get(store, &key).await
    }

    /// The kit under `key`, building it (and storing its segments) if its clips changed.
    pub async fn get(&self, store: &Store, key: &str) -> Result<Arc<MotionKit>> {
        let stamp = store.library_stamp(key).await?;
        if let Some(lib) = self.fresh(key, &stamp) {
            return Ok(lib);
        }
        let _guard = self.building.lock().await;
        if let Some(lib) = self.fresh(key, &stamp) {
            return Ok(lib);
        }
        let clips = store.library_clips(key).await?;
        let ids: Vec<String> = clips.iter().map(|(id, _)| id.clone()).collect();
        let motions: Vec<Clip> = clips.into_iter().map(|(_, c)| c).collect();
        let kit =
            tokio::task::spawn_blocking(move || on_build_pool(|| MotionKit::of_clips(motions)))
                .await
                .map_err(|e| {
                    StoreError::Invalid(format!("building the motion library stopped: {e}"))
                })??;
        store.store_segments(key, &ids, &kit.library).await?;
        let kit = Arc::new(kit);
        self.built
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(key.to_string(), (stamp, kit.clone()));
        Ok(kit)
    }

    fn fresh(&self, key: &str, stamp: &str) -> Option<Arc<MotionKit>> {
        let map = self.built.read().unwrap_or_else(|e| e.into_inner());
        map.get(key)
            .filter(|(s, _)| s == stamp)
            .map(|(_, l)| l.clone())
    }

    /// Stores the built-in library on first start (generated by ekonte's own code), and builds it.
    pub async fn ensure_builtin(&self, store: &Store) -> Result<Arc<MotionKit>> {
        store_builtin(store).await?;
        self.get(store, BUILTIN).await
    }
}

/// Stores the built-in library (generated by ekonte's own code) unless the database holds it.
pub async fn store_builtin(store: &Store) -> Result<()> {
    if store.builtin_clip_count().await? > 0 {
        return Ok(());
    }
    let clips = tokio::task::spawn_blocking(|| ekonte_motion::builtin::clips(BUILTIN_SEED))
        .await
        .map_err(|e| {
            StoreError::Invalid(format!("generating the built-in library stopped: {e}"))
        })?;
    let named: Vec<(String, Clip)> = clips
        .into_iter()
        .map(|c| (format!("builtin/{}.bvh", c.name), c))
        .collect();
    match store.replace_import(None, "builtin", &named).await {
        // Another server stored it at the same moment: use theirs.
        Ok(_) | Err(StoreError::Conflict(_)) => Ok(()),
        Err(e) => Err(e),
    }
}

/// A stored result of motion generation.
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct GeneratedMotion {
    pub storyboard_id: String,
    /// The panel it covers, or none for the whole storyboard.
    pub panel_id: Option<String>,
    pub job_id: String,
    /// The storyboard's revision when it was generated (older than the storyboard's own means
    /// edits came since).
    pub revision: i64,
    pub frames: i64,
    pub fps: f64,
    pub created_at: String,
    /// Every character's motion (`ekonte_motion::timeline::StoryboardMotion`).
    #[schema(value_type = Object)]
    pub motion: serde_json::Value,
}

impl Store {
    /// Stores (or replaces) the generated motion of a storyboard or one of its panels.
    pub async fn put_generated_motion(
        &self,
        storyboard_id: &str,
        panel_id: Option<&str>,
        job_id: &str,
        revision: i64,
        motion: &ekonte_motion::timeline::StoryboardMotion,
    ) -> Result<()> {
        sqlx::query(
            "INSERT INTO generated_motions (id, storyboard_id, panel_id, job_id, revision, frames, fps, data, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) \
             ON CONFLICT (storyboard_id, panel_id) DO UPDATE SET job_id = excluded.job_id, revision = excluded.revision, \
             frames = excluded.frames, fps = excluded.fps, data = excluded.data, created_at = excluded.created_at",
        )
        .bind(new_id())
        .bind(storyboard_id)
        .bind(panel_id.unwrap_or(""))
        .bind(job_id)
        .bind(revision)
        .bind(motion.frames as i64)
        .bind(motion.fps)
        .bind(crate::models::to_json(motion))
        .bind(now())
        .execute(&mut *self.conn().await?)
        .await?;
        Ok(())
    }

    /// The latest generated motion of a storyboard (or of one of its panels).
    pub async fn generated_motion(
        &self,
        storyboard_id: &str,
        panel_id: Option<&str>,
    ) -> Result<GeneratedMotion> {
        let row = sqlx::query(
            "SELECT storyboard_id, panel_id, job_id, revision, frames, fps, data, created_at FROM generated_motions \
             WHERE storyboard_id = $1 AND panel_id = $2",
        )
        .bind(storyboard_id)
        .bind(panel_id.unwrap_or(""))
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("generated motion"))?;
        let panel: String = row.try_get("panel_id")?;
        let data: String = row.try_get("data")?;
        Ok(GeneratedMotion {
            storyboard_id: row.try_get("storyboard_id")?,
            panel_id: (!panel.is_empty()).then_some(panel),
            job_id: row.try_get("job_id")?,
            revision: row.try_get("revision")?,
            frames: row.try_get("frames")?,
            fps: row.try_get("fps")?,
            created_at: row.try_get("created_at")?,
            motion: crate::models::from_json(&data)?,
        })
    }

    /// Every panel of a storyboard in order (all pages).
    pub async fn all_panels(&self, storyboard_id: &str) -> Result<Vec<crate::models::Panel>> {
        let mut out = Vec::new();
        let mut after: Option<String> = None;
        loop {
            let page = self
                .list_panels(storyboard_id, crate::page::MAX_LIMIT, after.as_deref())
                .await?;
            after = page.items.last().map(|p| p.position.clone());
            let more = page.next_cursor.is_some();
            out.extend(page.items);
            if !more {
                return Ok(out);
            }
        }
    }
}

/// A variation model as the API shows it: what it was built from and its spread (the model itself,
/// mean and modes, stays in the store and is read by generation).
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct MotionVariation {
    pub id: String,
    pub project_id: String,
    pub name: String,
    /// What the performances show (the first clip's content).
    pub content: String,
    /// The motion clips it was built from, in the order given.
    pub clip_ids: Vec<String>,
    /// The clip the others were aligned to (least total time-warping cost to them).
    pub medoid_clip_id: String,
    pub fps: f64,
    /// Frames of the common (aligned) timeline.
    pub frames: i64,
    /// Standard deviation along each principal mode of the spread, largest first.
    pub sigmas: Vec<f64>,
    /// Per frame of the common timeline, the RMS spread of the pose vector.
    pub spread: Vec<f64>,
    /// What a timeline clip's `motion_ref` says to use this variation.
    pub motion_ref: String,
    pub created_at: String,
}

const VARIATION_COLUMNS: &str =
    "id, project_id, name, content, clip_ids, medoid_clip_id, fps, frames, sigmas, spread, created_at";

/// The `motion_ref` of a timeline clip that uses a variation.
pub fn variation_ref(id: &str) -> String {
    format!("variation:{id}")
}

/// The variation id a `motion_ref` names, if it names one.
pub fn variation_of_ref(motion_ref: &str) -> Option<&str> {
    motion_ref.strip_prefix("variation:")
}

fn variation_from_row(row: &AnyRow) -> Result<MotionVariation> {
    let id: String = row.try_get("id")?;
    Ok(MotionVariation {
        motion_ref: variation_ref(&id),
        id,
        project_id: row.try_get("project_id")?,
        name: row.try_get("name")?,
        content: row.try_get("content")?,
        clip_ids: crate::models::from_json(&row.try_get::<String, _>("clip_ids")?)?,
        medoid_clip_id: row.try_get("medoid_clip_id")?,
        fps: row.try_get("fps")?,
        frames: row.try_get("frames")?,
        sigmas: crate::models::from_json(&row.try_get::<String, _>("sigmas")?)?,
        spread: crate::models::from_json(&row.try_get::<String, _>("spread")?)?,
        created_at: row.try_get("created_at")?,
    })
}

impl Store {
    /// Stores a variation model built from `clip_ids` (its medoid is `clip_ids[model.medoid]`).
    /// A name already used in the project is a conflict.
    pub async fn create_variation(
        &self,
        project_id: &str,
        name: &str,
        clip_ids: &[String],
        model: &ekonte_motion::variation::VariationModel,
    ) -> Result<MotionVariation> {
        let id = new_id();
        let medoid = clip_ids.get(model.medoid).cloned().unwrap_or_default();
        sqlx::query(
            "INSERT INTO motion_variations (id, project_id, name, content, clip_ids, medoid_clip_id, fps, frames, sigmas, spread, data, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12)",
        )
        .bind(&id)
        .bind(project_id)
        .bind(name)
        .bind(&model.label.content)
        .bind(crate::models::to_json(&clip_ids))
        .bind(medoid)
        .bind(model.fps)
        .bind(model.frames() as i64)
        .bind(crate::models::to_json(&model.sigmas))
        .bind(crate::models::to_json(&model.spread_per_frame()))
        .bind(crate::models::to_json(model))
        .bind(now())
        .execute(&mut *self.conn().await?)
        .await
        .map_err(crate::error::on_unique(format!(
            "the project already has a variation called `{name}`"
        )))?;
        self.variation(&id).await
    }

    pub async fn variation(&self, id: &str) -> Result<MotionVariation> {
        let row = sqlx::query(&format!(
            "SELECT {VARIATION_COLUMNS} FROM motion_variations WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("motion variation"))?;
        variation_from_row(&row)
    }

    /// A variation with its model, for generation and sampling.
    pub async fn variation_model(
        &self,
        id: &str,
    ) -> Result<(MotionVariation, ekonte_motion::variation::VariationModel)> {
        let row = sqlx::query(&format!(
            "SELECT {VARIATION_COLUMNS}, data FROM motion_variations WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("motion variation"))?;
        let data: String = row.try_get("data")?;
        Ok((variation_from_row(&row)?, crate::models::from_json(&data)?))
    }

    /// A project's variations, by id.
    pub async fn list_variations(
        &self,
        project_id: &str,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<MotionVariation>> {
        self.keyset_page(
            &format!(
            "SELECT {VARIATION_COLUMNS} FROM motion_variations WHERE project_id = $1 AND id > $2 ORDER BY id LIMIT $3"
        ),
            project_id,
            after,
            limit,
            variation_from_row,
            |v| v.id.clone(),
        )
        .await
    }

    pub async fn delete_variation(&self, id: &str) -> Result<()> {
        sqlx::query("DELETE FROM motion_variations WHERE id = $1")
            .bind(id)
            .execute(&mut *self.conn().await?)
            .await?;
        Ok(())
    }
}
