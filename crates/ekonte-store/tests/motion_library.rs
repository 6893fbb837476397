//! The persisted motion library on every backend: the built-in library is stored once and
//! segmented; clips read back to the same motion; a project's uploads join its own library.

use ekonte_motion::clip::Clip;
use ekonte_store::motion::{LibraryCache, BUILTIN};
use ekonte_store::testing::fresh_stores;

#[tokio::test]
async fn builtin_library_is_stored_segmented_and_cached() {
    for (backend, store) in fresh_stores().await {
        let cache = LibraryCache::default();
        let kit = cache.ensure_builtin(&store).await.unwrap();
        let lib = &kit.library;
        let n = store.builtin_clip_count().await.unwrap();
        assert!(n >= 14, "{backend}: {n} built-in clips");
        assert_eq!(n as usize, lib.clips.len());
        assert!(
            lib.frame_count() >= 180 * 30,
            "{backend}: at least 3 minutes"
        );
        // A second start stores nothing new and reuses the built library.
        let again = cache.ensure_builtin(&store).await.unwrap();
        assert!(std::sync::Arc::ptr_eq(&kit, &again));
        assert_eq!(store.builtin_clip_count().await.unwrap(), n);
        let segs = store.list_segments(BUILTIN, None, 200, None).await.unwrap();
        assert!(!segs.items.is_empty(), "{backend}: segments stored");
        let curve = store.segment_curve(&segs.items[0].id).await.unwrap();
        assert_eq!(
            curve.samples.len() as i64,
            curve.segment.end_frame - curve.segment.start_frame
        );
        assert_eq!(curve.coefficients.len(), lib.eigenspace.k());

        // Clips read back to the same motion (joint positions within 0.1 mm).
        let (_, project) = ekonte_store::testing::seed_project(&store).await;
        let page = store.list_motion_clips(&project, 200, None).await.unwrap();
        let first = &page.items[0];
        let back = store.motion_clip_data(&first.id).await.unwrap();
        let original = lib
            .clips
            .iter()
            .find(|c| c.name == back.name)
            .expect("same clip");
        let worst = original
            .positions()
            .iter()
            .zip(back.positions().iter())
            .map(|(a, b)| {
                a.0.iter()
                    .zip(b.0.iter())
                    .map(|(x, y)| (x - y).norm())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-4,
            "{backend}: round trip moved a joint by {worst} m"
        );

        // An upload makes the project's own library: built-in clips plus the upload.
        assert_eq!(store.library_key(&project).await.unwrap(), BUILTIN);
        let upload: Clip = original.slice(0, 60);
        store
            .replace_import(
                Some(&project),
                "job-1",
                &[("walk.bvh".into(), upload.clone())],
            )
            .await
            .unwrap();
        // Running the same import again replaces rather than duplicates.
        store
            .replace_import(Some(&project), "job-1", &[("walk.bvh".into(), upload)])
            .await
            .unwrap();
        assert_eq!(store.library_key(&project).await.unwrap(), project);
        let own = cache.for_project(&store, &project).await.unwrap();
        assert_eq!(own.library.clips.len(), lib.clips.len() + 1, "{backend}");
    }
}

/// A library's build runs on its own threads, its parallel work too: none of it waits in the
/// queue of rayon's pool, where the pose estimator's readings are refined.
#[test]
fn a_library_builds_on_threads_of_its_own() {
    use ekonte_store::motion::{on_build_pool, BUILD_THREAD};
    use rayon::prelude::*;
    let name = || std::thread::current().name().unwrap_or("").to_string();
    let (outer, inner) = on_build_pool(|| {
        let inner: Vec<String> = (0..64).into_par_iter().map(|_| name()).collect();
        (name(), inner)
    });
    assert!(
        outer.starts_with(BUILD_THREAD),
        "the build ran on {outer:?}"
    );
    for n in inner {
        assert!(
            n.starts_with(BUILD_THREAD),
            "its parallel work ran on {n:?}"
        );
    }
    // Called from the pool's own threads it runs there at once (a build inside a build).
    let nested = on_build_pool(|| on_build_pool(name));
    assert!(nested.starts_with(BUILD_THREAD), "{nested:?}");
    // Outside it, rayon's work runs on rayon's own pool.
    let global: Vec<String> = (0..8).into_par_iter().map(|_| name()).collect();
    assert!(global.iter().all(|n| !n.starts_with(BUILD_THREAD)));
}
