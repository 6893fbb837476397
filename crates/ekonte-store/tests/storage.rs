//! The storage API's behaviour, run against every backend (SQLite always, PostgreSQL when
//! `EKONTE_TEST_POSTGRES_URL` is set, which CI always does).

use ekonte_store::boards::{ClipFields, PanelFields, Placement};
use ekonte_store::domain::*;
use ekonte_store::projects::StatusFlags;
use ekonte_store::testing::fresh_stores;
use ekonte_store::{Store, StoreError};

fn name(s: &str) -> Name {
    Name::try_from(s).unwrap()
}

async fn user(store: &Store, email: &str) -> String {
    let email = Email::try_from(email.to_string()).unwrap();
    store
        .create_user(&email, &name("Someone"), "hash")
        .await
        .unwrap()
        .id
}

#[tokio::test]
async fn accounts_sessions_and_tokens() {
    for (backend, store) in fresh_stores().await {
        let email = Email::try_from("Ann@Example.com".to_string()).unwrap();
        let ann = store.create_user(&email, &name("Ann"), "h1").await.unwrap();
        assert_eq!(ann.email, "ann@example.com");
        let dup = store
            .create_user(&email, &name("Ann 2"), "h2")
            .await
            .unwrap_err();
        assert!(matches!(dup, StoreError::Conflict(_)), "{backend}: {dup:?}");
        let (u, hash) = store.user_credentials(&email).await.unwrap().unwrap();
        assert_eq!((u.id.as_str(), hash.as_str()), (ann.id.as_str(), "h1"));

        store
            .create_session("s1", &ann.id, "csrf1", &ekonte_store::now_plus(3600))
            .await
            .unwrap();
        store
            .create_session("s2", &ann.id, "csrf2", &ekonte_store::now_plus(3600))
            .await
            .unwrap();
        store
            .create_session("old", &ann.id, "c", &ekonte_store::now_plus(-10))
            .await
            .unwrap();
        assert_eq!(
            store.session("s1").await.unwrap().unwrap().csrf_token,
            "csrf1"
        );
        assert!(
            store.session("old").await.unwrap().is_none(),
            "{backend}: expired session"
        );
        store.set_password(&ann.id, "h3", Some("s1")).await.unwrap();
        assert!(store.session("s1").await.unwrap().is_some());
        assert!(
            store.session("s2").await.unwrap().is_none(),
            "{backend}: other sessions end"
        );
        assert_eq!(store.password_hash(&ann.id).await.unwrap(), "h3");

        let p = store
            .create_project(&ann.id, &name("P"), Fps::try_from(24).unwrap())
            .await
            .unwrap();
        let t = store
            .create_token(
                &ann.id,
                &name("ci"),
                "th",
                TokenScope::Read,
                std::slice::from_ref(&p.id),
            )
            .await
            .unwrap();
        let grant = store.token_grant("th").await.unwrap().unwrap();
        assert_eq!(
            (grant.scope, grant.projects.clone()),
            (TokenScope::Read, vec![p.id.clone()])
        );
        let bob = user(&store, "bob@example.com").await;
        assert!(matches!(
            store.revoke_token(&bob, &t.id).await,
            Err(StoreError::NotFound(_))
        ));
        store.revoke_token(&ann.id, &t.id).await.unwrap();
        assert!(
            store.token_grant("th").await.unwrap().is_none(),
            "{backend}: revoked"
        );
        let page = store.list_tokens(&ann.id, 10, None).await.unwrap();
        assert!(page.items[0].revoked_at.is_some());
    }
}

#[tokio::test]
async fn projects_members_and_the_last_owner() {
    for (backend, store) in fresh_stores().await {
        let ann = user(&store, "ann@example.com").await;
        let bob = user(&store, "bob@example.com").await;
        let p = store
            .create_project(&ann, &name("Short film"), Fps::try_from(24).unwrap())
            .await
            .unwrap();
        assert_eq!(store.role(&p.id, &ann).await.unwrap(), Some(Role::Owner));
        assert_eq!(store.role(&p.id, &bob).await.unwrap(), None);
        assert!(matches!(
            store.project(&p.id, &bob).await,
            Err(StoreError::NotFound(_))
        ));

        store.add_member(&p.id, &bob, Role::Viewer).await.unwrap();
        assert!(matches!(
            store.add_member(&p.id, &bob, Role::Editor).await,
            Err(StoreError::Conflict(_))
        ));
        // The only owner can neither leave nor step down.
        assert!(
            matches!(
                store.remove_member(&p.id, &ann).await,
                Err(StoreError::Invalid(_))
            ),
            "{backend}"
        );
        assert!(matches!(
            store.set_role(&p.id, &ann, Role::Editor).await,
            Err(StoreError::Invalid(_))
        ));
        store.set_role(&p.id, &bob, Role::Owner).await.unwrap();
        store.set_role(&p.id, &ann, Role::Editor).await.unwrap();
        store.remove_member(&p.id, &ann).await.unwrap();
        assert_eq!(store.role(&p.id, &ann).await.unwrap(), None);

        // Statuses are seeded in order, with Todo the default.
        let statuses = store.list_statuses(&p.id).await.unwrap();
        let names: Vec<_> = statuses
            .iter()
            .map(|s| (s.name.as_str(), s.color.as_str()))
            .collect();
        assert_eq!(
            names,
            [
                ("Todo", "#f5f5f5"),
                ("WIP", "#3273dc"),
                ("Waiting for approval", "#ab26ff"),
                ("Retake", "#ff3860"),
                ("Done", "#22d160")
            ]
        );
        assert!(statuses[0].is_default && statuses[1].is_wip && statuses[2].is_feedback);
        assert!(statuses[3].is_retake && statuses[4].is_done);
        let flags = StatusFlags {
            is_default: true,
            ..Default::default()
        };
        let layout = store
            .create_status(
                &p.id,
                &name("Layout"),
                &Color::try_from("#123456").unwrap(),
                flags,
                None,
            )
            .await
            .unwrap();
        assert_eq!(layout.sort_order, 5);
        let statuses = store.list_statuses(&p.id).await.unwrap();
        assert_eq!(
            statuses.iter().filter(|s| s.is_default).count(),
            1,
            "{backend}: one default"
        );
        let dup = store
            .create_status(
                &p.id,
                &name("Layout"),
                &Color::try_from("#123456").unwrap(),
                StatusFlags::default(),
                None,
            )
            .await;
        assert!(matches!(dup, Err(StoreError::Conflict(_))));

        // Pagination walks every project exactly once.
        for i in 0..5 {
            store
                .create_project(&bob, &name(&format!("P{i}")), Fps::try_from(30).unwrap())
                .await
                .unwrap();
        }
        let mut seen = Vec::new();
        let mut cursor: Option<String> = None;
        loop {
            let page = store
                .list_projects(&bob, None, 2, cursor.as_deref())
                .await
                .unwrap();
            seen.extend(page.items.iter().map(|p| p.id.clone()));
            match page.next_cursor {
                Some(c) => cursor = Some(String::from_utf8(hex_decode(&c)).unwrap()),
                None => break,
            }
        }
        assert_eq!(seen.len(), 6, "{backend}");
        let only = vec![p.id.clone()];
        let filtered = store
            .list_projects(&bob, Some(&only), 50, None)
            .await
            .unwrap();
        assert_eq!(filtered.items.len(), 1);
    }
}

fn hex_decode(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

#[tokio::test]
async fn panels_keep_their_order_and_revisions_rise() {
    for (backend, store) in fresh_stores().await {
        let ann = user(&store, "ann@example.com").await;
        let p = store
            .create_project(&ann, &name("P"), Fps::try_from(24).unwrap())
            .await
            .unwrap();
        let sb = store
            .create_storyboard(&p.id, &Title::try_from("Seq 1").unwrap())
            .await
            .unwrap();
        let fields = PanelFields::default();
        let a = store
            .create_panel(&sb.id, &Placement::default(), &fields)
            .await
            .unwrap();
        let c = store
            .create_panel(&sb.id, &Placement::default(), &fields)
            .await
            .unwrap();
        let b = store
            .create_panel(
                &sb.id,
                &Placement {
                    after: Some(a.id.clone()),
                    before: None,
                },
                &fields,
            )
            .await
            .unwrap();
        let order = |store: Store, sb: String| async move {
            store
                .list_panels(&sb, 50, None)
                .await
                .unwrap()
                .items
                .into_iter()
                .map(|p| p.id)
                .collect::<Vec<_>>()
        };
        assert_eq!(
            order(store.clone(), sb.id.clone()).await,
            [a.id.clone(), b.id.clone(), c.id.clone()],
            "{backend}"
        );
        assert_eq!(a.duration_frames, 48);
        assert!(a.status_id.is_some(), "new panels take the default status");

        store
            .move_panel(
                &c.id,
                &Placement {
                    after: None,
                    before: Some(a.id.clone()),
                },
            )
            .await
            .unwrap();
        assert_eq!(
            order(store.clone(), sb.id.clone()).await,
            [c.id.clone(), a.id.clone(), b.id.clone()]
        );
        store
            .move_panel(&c.id, &Placement::default())
            .await
            .unwrap();
        assert_eq!(
            order(store.clone(), sb.id.clone()).await,
            [a.id.clone(), b.id.clone(), c.id.clone()]
        );

        // Many concurrent inserts between the same two panels: none collide, all are kept.
        let mut tasks = Vec::new();
        for _ in 0..20 {
            let (store, sb, a) = (store.clone(), sb.id.clone(), a.id.clone());
            tasks.push(tokio::spawn(async move {
                store
                    .create_panel(
                        &sb,
                        &Placement {
                            after: Some(a),
                            before: None,
                        },
                        &PanelFields::default(),
                    )
                    .await
            }));
        }
        for t in tasks {
            t.await
                .unwrap()
                .unwrap_or_else(|e| panic!("{backend}: concurrent insert failed: {e}"));
        }
        let all = order(store.clone(), sb.id.clone()).await;
        assert_eq!(all.len(), 23);
        assert_eq!(all.first(), Some(&a.id));
        assert_eq!(all[all.len() - 2..], [b.id.clone(), c.id.clone()]);

        let before = store.storyboard(&sb.id).await.unwrap().revision;
        let upd = PanelFields {
            dialogue: Some(LongText::try_from("Hello!").unwrap()),
            duration_frames: Some(DurationFrames::try_from(72).unwrap()),
            ..Default::default()
        };
        let a2 = store.update_panel(&a.id, &upd).await.unwrap();
        assert_eq!((a2.dialogue.as_str(), a2.duration_frames), ("Hello!", 72));
        assert_eq!(store.storyboard(&sb.id).await.unwrap().revision, before + 1);

        // Status change with history.
        let statuses = store.list_statuses(&p.id).await.unwrap();
        let change = store
            .set_panel_status(
                &a.id,
                &statuses[1].id,
                Some(&ann),
                &LongText::try_from("started").unwrap(),
            )
            .await
            .unwrap();
        assert_eq!(
            change.from_status_id.as_deref(),
            Some(statuses[0].id.as_str())
        );
        let hist = store.status_history(&a.id, 10, None).await.unwrap();
        assert_eq!(hist.items.len(), 1);
        assert_eq!(hist.items[0].comment, "started");

        // Another project's status is refused.
        let other = store
            .create_project(&ann, &name("Other"), Fps::try_from(24).unwrap())
            .await
            .unwrap();
        let foreign = store.list_statuses(&other.id).await.unwrap()[0].id.clone();
        assert!(matches!(
            store
                .set_panel_status(&a.id, &foreign, None, &LongText::try_from("").unwrap())
                .await,
            Err(StoreError::Invalid(_))
        ));

        store.delete_panel(&b.id).await.unwrap();
        assert!(matches!(
            store.panel(&b.id).await,
            Err(StoreError::NotFound(_))
        ));
        store.delete_storyboard(&sb.id).await.unwrap();
        assert!(
            matches!(store.panel(&a.id).await, Err(StoreError::NotFound(_))),
            "{backend}: cascade"
        );
    }
}

/// A project of one character (Hero) and a storyboard of one panel, by a new user.
async fn a_panel_and_a_character(
    store: &Store,
) -> (
    ekonte_store::models::Character,
    ekonte_store::models::Storyboard,
    ekonte_store::models::Panel,
) {
    let ann = user(store, "ann@example.com").await;
    let p = store
        .create_project(&ann, &name("P"), Fps::try_from(24).unwrap())
        .await
        .unwrap();
    let hero = store
        .create_character(
            &p.id,
            &name("Hero"),
            &Color::try_from("#ff0000").unwrap(),
            &Proportions::default(),
        )
        .await
        .unwrap();
    let sb = store
        .create_storyboard(&p.id, &Title::try_from("S").unwrap())
        .await
        .unwrap();
    let panel = store
        .create_panel(&sb.id, &Placement::default(), &PanelFields::default())
        .await
        .unwrap();
    (hero, sb, panel)
}

#[tokio::test]
async fn figures_and_timeline_clips() {
    for (backend, store) in fresh_stores().await {
        let (hero, _, panel) = a_panel_and_a_character(&store).await;
        let strokes = serde_json::json!([{"points": [[10.0, 10.0], [20.0, 40.0]]}]);
        let put = store
            .put_figure(&panel.id, &hero.id, &strokes)
            .await
            .unwrap();
        assert!(put.readable, "{backend}: one line reads (as a torso)");
        let f = put.figure;
        assert_eq!(f.strokes, strokes);
        assert!(f.pose.is_none());
        let strokes2 = serde_json::json!([{"points": [[1.0, 1.0], [2.0, 2.0]], "part": "torso"}]);
        let put2 = store
            .put_figure(&panel.id, &hero.id, &strokes2)
            .await
            .unwrap();
        assert!(
            !put2.readable,
            "{backend}: a figure 1.4 px tall is too small to read"
        );
        let f2 = put2.figure;
        assert_eq!(
            (f2.id.as_str(), &f2.strokes),
            (f.id.as_str(), &strokes2),
            "{backend}: upsert keeps the figure"
        );
        let alts =
            serde_json::json!([{"joints": {}, "score": 1.0}, {"joints": {"x": 1}, "score": 0.5}]);
        store
            .set_figure_pose(&panel.id, &hero.id, &alts[0], &alts)
            .await
            .unwrap();
        let chosen = store
            .choose_alternative(&panel.id, &hero.id, 1)
            .await
            .unwrap();
        assert_eq!((chosen.chosen, chosen.pose.as_ref()), (1, Some(&alts[1])));
        assert!(matches!(
            store.choose_alternative(&panel.id, &hero.id, 5).await,
            Err(StoreError::Invalid(_))
        ));

        let fields = ClipFields {
            character_id: hero.id.clone(),
            start_frame: Frame::try_from(0).unwrap(),
            end_frame: Frame::try_from(24).unwrap(),
            speed: Speed::try_from(1.0).unwrap(),
            motion_ref: None,
            variation_seed: Some(7),
            variation_amount: Amount::try_from(0.5).unwrap(),
        };
        let clip = store.create_clip(&panel.id, &fields).await.unwrap();
        assert_eq!(
            (clip.start_frame, clip.end_frame, clip.variation_seed),
            (0, 24, Some(7))
        );
        let too_long = ClipFields {
            end_frame: Frame::try_from(1000).unwrap(),
            ..fields.clone()
        };
        assert!(matches!(
            store.create_clip(&panel.id, &too_long).await,
            Err(StoreError::Invalid(_))
        ));
        let backwards = ClipFields {
            start_frame: Frame::try_from(30).unwrap(),
            end_frame: Frame::try_from(10).unwrap(),
            ..fields.clone()
        };
        assert!(matches!(
            store.update_clip(&clip.id, &backwards).await,
            Err(StoreError::Invalid(_))
        ));
        assert_eq!(store.list_clips(&panel.id).await.unwrap().len(), 1);
        store.delete_clip(&clip.id).await.unwrap();
        assert!(store.list_clips(&panel.id).await.unwrap().is_empty());

        // Deleting the character removes its figures.
        store.delete_character(&hero.id).await.unwrap();
        assert!(
            store.list_figures(&panel.id).await.unwrap().is_empty(),
            "{backend}"
        );
    }
}

/// A figure of `strokes` on the panel for the character, given a pose as if estimated.
async fn drawn_and_posed(
    store: &Store,
    panel: &str,
    character: &str,
    strokes: &serde_json::Value,
) -> ekonte_store::models::Figure {
    let pose = serde_json::json!({"joints": {"pelvis": [0.0, 0.0, -3.0]}, "score": 1.0});
    store.put_figure(panel, character, strokes).await.unwrap();
    store
        .set_figure_pose(panel, character, &pose, &serde_json::json!([pose.clone()]))
        .await
        .unwrap()
}

#[tokio::test]
async fn a_figure_whose_strokes_cannot_be_read_holds_no_pose() {
    use ekonte_store::boards::strokes_fingerprint;
    use serde_json::json;
    for (backend, store) in fresh_stores().await {
        let (hero, sb, panel) = a_panel_and_a_character(&store).await;
        let torso = json!({"id": "t", "points": [[640.0, 200.0], [640.0, 400.0]]});
        let leg = json!({"id": "l", "points": [[640.0, 400.0], [600.0, 560.0]]});
        let dot = json!({"id": "d", "points": [[20.0, 20.0]]});
        let posed = |what: &str, f: &ekonte_store::models::Figure, expect: bool| {
            assert_eq!(
                (
                    f.pose.is_some(),
                    f.alternatives.as_array().map_or(0, |a| a.len())
                ),
                (expect, usize::from(expect)),
                "{backend}: {what}"
            );
        };

        // Replaced by a dot: the pose of the figure that was there goes with it.
        let f = drawn_and_posed(&store, &panel.id, &hero.id, &json!([torso, leg])).await;
        let f2 = store
            .put_figure(&panel.id, &hero.id, &json!([torso, leg, dot]))
            .await
            .unwrap();
        assert!(f2.readable, "{backend}: a dot beside a figure");
        posed(
            "readable strokes with a dot added keep their pose",
            &f2.figure,
            true,
        );

        // Malformed strokes are refused, naming the stroke and point, and change nothing.
        for (bad, says) in [
            (
                json!([torso, {"points": [[640.0, 400.0], [1e9, 560.0]]}]),
                "stroke 1",
            ),
            (
                json!([torso, {"points": [[640.0, 400.0]], "part": "tail"}]),
                "tail",
            ),
            (json!([torso, {"points": "none"}]), "strokes[1]"),
        ] {
            let err = store
                .put_figure(&panel.id, &hero.id, &bad)
                .await
                .unwrap_err();
            assert!(err.to_string().contains(says), "{backend}: {err}");
            let kept = store.figure(&panel.id, &hero.id).await.unwrap();
            assert_eq!(
                (&kept.strokes, kept.pose.is_some()),
                (&json!([torso, leg, dot]), true),
                "{backend}: {err}"
            );
        }

        let f3 = store
            .put_figure(&panel.id, &hero.id, &json!([dot]))
            .await
            .unwrap();
        assert!(!f3.readable, "{backend}: a dot alone");
        let f3 = f3.figure;
        posed("a dot holds no pose", &f3, false);
        assert_eq!(f3.id, f.id, "{backend}: the figure stays");

        // Erased stroke by stroke: the pose stays while the strokes can be read.
        drawn_and_posed(&store, &panel.id, &hero.id, &json!([torso, leg])).await;
        let added = store.add_stroke(&panel.id, &hero.id, &dot).await.unwrap();
        assert!(added.changed && added.readable, "{backend}: {added:?}");
        posed("a stroke added", &added.figure.unwrap(), true);
        // The same id again changes nothing, so there is nothing new to read.
        let again = store.add_stroke(&panel.id, &hero.id, &dot).await.unwrap();
        assert!(!again.changed && !again.readable, "{backend}: {again:?}");
        for id in ["l", "t"] {
            let erased = store.remove_stroke(&panel.id, &hero.id, id).await.unwrap();
            assert!(erased.changed, "{backend}: stroke {id}");
            // The torso and the dot still read; the dot alone does not.
            assert_eq!(erased.readable, id == "l", "{backend}: stroke {id}");
            posed(
                &format!("stroke {id} erased"),
                &erased.figure.unwrap(),
                id == "l",
            );
        }

        // An estimate that failed empties the pose, unless the strokes changed since it started.
        let strokes = json!([torso, leg]);
        drawn_and_posed(&store, &panel.id, &hero.id, &strokes).await;
        let stale = strokes_fingerprint(&json!([torso]));
        assert!(!store
            .clear_figure_pose_if_current(&panel.id, &hero.id, &stale)
            .await
            .unwrap());
        let f6 = store.figure(&panel.id, &hero.id).await.unwrap();
        posed("a stale failure changes nothing", &f6, true);
        let revision = store.storyboard(&sb.id).await.unwrap().revision;
        assert!(store
            .clear_figure_pose_if_current(&panel.id, &hero.id, &strokes_fingerprint(&strokes))
            .await
            .unwrap());
        let f7 = store.figure(&panel.id, &hero.id).await.unwrap();
        posed(
            "a failure of the current strokes empties the pose",
            &f7,
            false,
        );
        assert_eq!(f7.strokes, strokes, "{backend}: the strokes stay");
        assert!(
            store.storyboard(&sb.id).await.unwrap().revision > revision,
            "{backend}: the change is a revision others hear of"
        );
    }
}
