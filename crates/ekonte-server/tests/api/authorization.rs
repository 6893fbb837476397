//! Authorisation on every route, proven by one table: each route × {anonymous, signed-in
//! non-member, viewer, editor, owner, API token without the project, read-only token} → the
//! expected status. The table must list exactly the routes the OpenAPI document (generated from
//! the router) has, so a new route without a row fails this test.
//!
//! Every cell runs against fresh rows (made through the storage API), so a DELETE in one cell
//! cannot change the answer of the next.

use crate::common::{spawn_apps, Auth, Client, TestApp};
use ekonte_store::boards::{ClipFields, PanelFields, Placement};
use ekonte_store::domain::*;
use ekonte_store::projects::StatusFlags;
use ekonte_store::{hash_token, Store};
use futures::StreamExt;
use reqwest::Method;
use serde_json::{json, Value};
use std::collections::{BTreeSet, HashMap};

const PRINCIPALS: [&str; 7] = [
    "anonymous",
    "non-member",
    "viewer",
    "editor",
    "owner",
    "token-elsewhere",
    "token-read",
];

/// One row: method, path template, body template, expected status per principal (in PRINCIPALS
/// order). Templates use {project}, {storyboard}, {panel}, {panel2}, {character}, {clip},
/// {status}, {wip}, {member}, {outsider_email}, {token}, {job}, {motion_clip}, {motion_clip2},
/// {variation}, {segment}, {unique}, {message}; the body `multipart` uploads a small BVH file,
/// `sketch` sends a stick figure's sketch and `sketches` a body request of one.
#[rustfmt::skip]
const TABLE: &[(&str, &str, &str, [u16; 7])] = &[
    ("POST", "/api/v1/auth/register", r#"{"email":"new{unique}@example.com","name":"N","password":"password123"}"#, [201, 201, 201, 201, 201, 201, 201]),
    ("POST", "/api/v1/auth/login", r#"{"email":"login@example.com","password":"password123"}"#, [200, 200, 200, 200, 200, 200, 200]),
    ("POST", "/api/v1/auth/logout", "{}", [401, 204, 204, 204, 204, 204, 204]),
    ("POST", "/api/v1/auth/password", r#"{"current_password":"password123","new_password":"password123"}"#, [401, 204, 204, 204, 204, 403, 403]),
    ("GET", "/api/v1/auth/me", "", [401, 200, 200, 200, 200, 200, 200]),
    ("PATCH", "/api/v1/auth/me", r#"{"name":"Renamed"}"#, [401, 200, 200, 200, 200, 403, 403]),
    ("GET", "/api/v1/tokens", "", [401, 200, 200, 200, 200, 403, 403]),
    ("POST", "/api/v1/tokens", r#"{"name":"t","scope":"read","projects":["{project}"]}"#, [401, 422, 201, 201, 201, 403, 403]),
    ("DELETE", "/api/v1/tokens/{token}", "", [401, 404, 404, 404, 204, 403, 403]),
    ("GET", "/api/v1/projects", "", [401, 200, 200, 200, 200, 200, 200]),
    ("POST", "/api/v1/projects", r#"{"name":"Mine"}"#, [401, 201, 201, 201, 201, 403, 403]),
    ("GET", "/api/v1/projects/{project}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("PATCH", "/api/v1/projects/{project}", r#"{"name":"Renamed"}"#, [401, 404, 403, 403, 200, 404, 403]),
    ("DELETE", "/api/v1/projects/{project}", "", [401, 404, 403, 403, 204, 404, 403]),
    ("GET", "/api/v1/projects/{project}/members", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/projects/{project}/members", r#"{"email":"{outsider_email}","role":"viewer"}"#, [401, 404, 403, 403, 201, 404, 403]),
    ("PATCH", "/api/v1/projects/{project}/members/{member}", r#"{"role":"editor"}"#, [401, 404, 403, 403, 200, 404, 403]),
    ("DELETE", "/api/v1/projects/{project}/members/{member}", "", [401, 404, 403, 403, 204, 404, 403]),
    ("GET", "/api/v1/projects/{project}/characters", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/projects/{project}/characters", r##"{"name":"Sidekick","color":"#00aa00"}"##, [401, 404, 403, 201, 201, 404, 403]),
    ("GET", "/api/v1/characters/{character}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("PATCH", "/api/v1/characters/{character}", r#"{"name":"Hero 2"}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("DELETE", "/api/v1/characters/{character}", "", [401, 404, 403, 204, 204, 404, 403]),
    ("POST", "/api/v1/characters/{character}/read-body", "{}", [401, 404, 403, 202, 202, 404, 403]),
    ("GET", "/api/v1/projects/{project}/statuses", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/projects/{project}/statuses", r##"{"name":"Animation","color":"#ffaa00"}"##, [401, 404, 403, 403, 201, 404, 403]),
    ("PATCH", "/api/v1/statuses/{status}", r##"{"color":"#000000"}"##, [401, 404, 403, 403, 200, 404, 403]),
    ("DELETE", "/api/v1/statuses/{status}", "", [401, 404, 403, 403, 204, 404, 403]),
    ("GET", "/api/v1/projects/{project}/storyboards", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/projects/{project}/storyboards", r#"{"title":"New"}"#, [401, 404, 403, 201, 201, 404, 403]),
    ("GET", "/api/v1/storyboards/{storyboard}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("PATCH", "/api/v1/storyboards/{storyboard}", r#"{"title":"Renamed"}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("DELETE", "/api/v1/storyboards/{storyboard}", "", [401, 404, 403, 204, 204, 404, 403]),
    ("GET", "/api/v1/storyboards/{storyboard}/panels", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/storyboards/{storyboard}/panels", r#"{"after":"{panel}"}"#, [401, 404, 403, 201, 201, 404, 403]),
    ("GET", "/api/v1/panels/{panel}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("PATCH", "/api/v1/panels/{panel}", r#"{"dialogue":"Hi"}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("DELETE", "/api/v1/panels/{panel}", "", [401, 404, 403, 204, 204, 404, 403]),
    ("POST", "/api/v1/panels/{panel2}/move", r#"{"before":"{panel}"}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("PUT", "/api/v1/panels/{panel}/status", r#"{"status_id":"{wip}"}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("GET", "/api/v1/panels/{panel}/status-history", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/panels/{panel}/figures", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/panels/{panel}/figures/{character}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("PUT", "/api/v1/panels/{panel}/figures/{character}", r#"{"strokes":[{"points":[[1,2],[3,4]]}]}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("DELETE", "/api/v1/panels/{panel}/figures/{character}", "", [401, 404, 403, 204, 204, 404, 403]),
    ("POST", "/api/v1/panels/{panel}/figures/{character}/choose", r#"{"index":1}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("GET", "/api/v1/panels/{panel}/clips", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/panels/{panel}/clips", r#"{"character_id":"{character}","start_frame":0,"end_frame":24}"#, [401, 404, 403, 201, 201, 404, 403]),
    ("GET", "/api/v1/clips/{clip}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("PUT", "/api/v1/clips/{clip}", r#"{"character_id":"{character}","start_frame":4,"end_frame":20,"speed":0.5}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("DELETE", "/api/v1/clips/{clip}", "", [401, 404, 403, 204, 204, 404, 403]),
    ("GET", "/api/v1/projects/{project}/jobs", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/projects/{project}/jobs", r#"{"kind":"noop"}"#, [401, 404, 403, 202, 202, 404, 403]),
    ("GET", "/api/v1/jobs/{job}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/jobs/{job}/cancel", "{}", [401, 404, 403, 200, 200, 404, 403]),
    ("GET", "/api/v1/projects/{project}/motion/clips", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/projects/{project}/motion/clips", "multipart", [401, 404, 403, 202, 202, 404, 403]),
    ("GET", "/api/v1/projects/{project}/motion/clips/{motion_clip}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("DELETE", "/api/v1/projects/{project}/motion/clips/{motion_clip}", "", [401, 404, 403, 204, 204, 404, 403]),
    ("GET", "/api/v1/projects/{project}/motion/clips/{motion_clip}/bvh", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/projects/{project}/motion/segments", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/projects/{project}/motion/segments/{segment}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/projects/{project}/motion/variations", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/projects/{project}/motion/variations", r#"{"name":"Swings","clip_ids":["{motion_clip}","{motion_clip2}"]}"#, [401, 404, 403, 201, 201, 404, 403]),
    ("GET", "/api/v1/projects/{project}/motion/variations/{variation}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("DELETE", "/api/v1/projects/{project}/motion/variations/{variation}", "", [401, 404, 403, 204, 204, 404, 403]),
    ("GET", "/api/v1/projects/{project}/motion/variations/{variation}/sample", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/pose/estimate?project_id={project}", "sketch", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/pose/body?project_id={project}", "sketches", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/panels/{panel}/figures/{character}/estimate", "{}", [401, 404, 403, 202, 202, 404, 403]),
    ("POST", "/api/v1/panels/{panel}/figures/{character}/flip", r#"{"part":"forearm_l"}"#, [401, 404, 403, 200, 200, 404, 403]),
    ("POST", "/api/v1/storyboards/{storyboard}/motion", "{}", [401, 404, 403, 202, 202, 404, 403]),
    ("POST", "/api/v1/panels/{panel}/motion", "{}", [401, 404, 403, 202, 202, 404, 403]),
    ("GET", "/api/v1/storyboards/{storyboard}/motion", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/storyboards/{storyboard}/motion/bvh", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/storyboards/{storyboard}/motion/glb", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/panels/{panel}/progress", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/storyboards/{storyboard}/progress", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/storyboards/{storyboard}/messages", "", [401, 404, 200, 200, 200, 404, 200]),
    ("POST", "/api/v1/storyboards/{storyboard}/messages", r#"{"body":"Hi @Editor","panel_id":"{panel}","annotation":[{"points":[[1,2],[3,4]]}]}"#, [401, 404, 403, 201, 201, 404, 403]),
    ("GET", "/api/v1/messages/{message}", "", [401, 404, 200, 200, 200, 404, 200]),
    ("PATCH", "/api/v1/messages/{message}", r#"{"body":"Edited"}"#, [401, 404, 403, 403, 200, 404, 403]),
    ("DELETE", "/api/v1/messages/{message}", "", [401, 404, 403, 403, 204, 404, 403]),
    ("POST", "/api/v1/messages/{message}/resolve", "{}", [401, 404, 403, 200, 200, 404, 403]),
    ("POST", "/api/v1/messages/{message}/reopen", "{}", [401, 404, 403, 200, 200, 404, 403]),
    ("POST", "/api/v1/messages/{message}/mail", r#"{"to":["{member}"]}"#, [401, 404, 403, 202, 202, 404, 403]),
    ("GET", "/api/v1/projects/{project}/outbox", "", [401, 404, 200, 200, 200, 404, 200]),
    ("GET", "/api/v1/notifications", "", [401, 200, 200, 200, 200, 403, 403]),
    ("GET", "/api/v1/notifications/unread-count", "", [401, 200, 200, 200, 200, 403, 403]),
    ("POST", "/api/v1/notifications/read", "{}", [401, 200, 200, 200, 200, 403, 403]),
    ("POST", "/api/v1/projects/{project}/mail/digest", "{}", [401, 404, 403, 403, 202, 404, 403]),
    ("GET", "/api/v1/storyboards/{storyboard}/live", "", [401, 404, 426, 426, 426, 404, 426]),
];

struct People {
    owner: Client,
    editor: Client,
    viewer: Client,
    stranger: Client,
    /// The owner's token for a project of its own, not the one under test.
    elsewhere: Client,
    /// Added to each fresh project as a viewer, to be promoted or removed.
    member_id: String,
    outsider_email: String,
}

fn name(s: &str) -> Name {
    Name::try_from(s).unwrap()
}

/// Fresh rows for one cell: a project with the people in it, a storyboard with two panels, a
/// character with a figure (with two alternatives) and a clip, an extra status, a token to revoke.
async fn fixture(
    store: &Store,
    people: &People,
    n: usize,
    with_segments: bool,
) -> (HashMap<&'static str, String>, Client) {
    let owner = people.owner.user_id.clone().unwrap();
    let p = store
        .create_project(&owner, &name("Film"), Fps::try_from(24).unwrap())
        .await
        .unwrap();
    store
        .add_member(&p.id, people.editor.user_id.as_ref().unwrap(), Role::Editor)
        .await
        .unwrap();
    store
        .add_member(&p.id, people.viewer.user_id.as_ref().unwrap(), Role::Viewer)
        .await
        .unwrap();
    store
        .add_member(&p.id, &people.member_id, Role::Viewer)
        .await
        .unwrap();
    let sb = store
        .create_storyboard(&p.id, &Title::try_from("S").unwrap())
        .await
        .unwrap();
    let a = store
        .create_panel(&sb.id, &Placement::default(), &PanelFields::default())
        .await
        .unwrap();
    let b = store
        .create_panel(&sb.id, &Placement::default(), &PanelFields::default())
        .await
        .unwrap();
    let c = store
        .create_character(
            &p.id,
            &name("Hero"),
            &Color::try_from("#ff0000").unwrap(),
            &Proportions::default(),
        )
        .await
        .unwrap();
    store
        .put_figure(&a.id, &c.id, &stick_figure())
        .await
        .unwrap();
    let rest = ekonte_motion::Skeleton::standard().rest_positions();
    let alts = json!([{"joints": rest, "score": 1.0}, {"joints": rest, "score": 0.5}]);
    store
        .set_figure_pose(&a.id, &c.id, &alts[0], &alts)
        .await
        .unwrap();
    let clip = store
        .create_clip(
            &a.id,
            &ClipFields {
                character_id: c.id.clone(),
                start_frame: Frame::try_from(0).unwrap(),
                end_frame: Frame::try_from(24).unwrap(),
                speed: Speed::try_from(1.0).unwrap(),
                motion_ref: None,
                variation_seed: None,
                variation_amount: Amount::try_from(0.0).unwrap(),
            },
        )
        .await
        .unwrap();
    let statuses = store.list_statuses(&p.id).await.unwrap();
    let extra = store
        .create_status(
            &p.id,
            &name("Layout"),
            &Color::try_from("#123456").unwrap(),
            StatusFlags::default(),
            None,
        )
        .await
        .unwrap();
    let doomed = store
        .create_token(
            &owner,
            &name("doomed"),
            &hash_token(&format!("doomed-{n}")),
            TokenScope::Write,
            std::slice::from_ref(&p.id),
        )
        .await
        .unwrap();
    let job = store
        .enqueue(ekonte_store::jobs::NewJob::new("noop", json!({})).in_project(&p.id))
        .await
        .unwrap();
    let motions = [
        small_clip(1.0),
        ekonte_motion::Clip {
            name: "swing2".into(),
            ..small_clip(0.6)
        },
    ];
    let stored = store
        .replace_import(
            Some(&p.id),
            &format!("job-{n}"),
            &[
                ("m.bvh".into(), motions[0].clone()),
                ("m2.bvh".into(), motions[1].clone()),
            ],
        )
        .await
        .unwrap();
    let variation = store
        .create_variation(
            &p.id,
            "Swing",
            &[stored[0].id.clone(), stored[1].id.clone()],
            &ekonte_motion::variation::VariationModel::fit(&motions).unwrap(),
        )
        .await
        .unwrap();
    // Building a library costs; only the segment routes need one.
    let segment = if with_segments {
        let cache = ekonte_store::motion::LibraryCache::default();
        let kit = cache.for_project(store, &p.id).await.unwrap();
        // A generated motion to read back: the figure standing on the first panel.
        let board = ekonte_motion::timeline::Storyboard {
            fps: 24.0,
            panels: vec![ekonte_motion::timeline::Panel {
                id: a.id.clone(),
                duration: 24,
                tracks: vec![ekonte_motion::timeline::Track {
                    character: c.id.clone(),
                    keys: vec![ekonte_motion::timeline::TrackKey {
                        frame: 0,
                        joints: rest,
                    }],
                    clip: None,
                }],
            }],
        };
        let motion = ekonte_motion::timeline::generate_storyboard(
            &board,
            &kit.index,
            &Default::default(),
            &Default::default(),
        )
        .unwrap();
        store
            .put_generated_motion(&sb.id, None, "job", 1, &motion)
            .await
            .unwrap();
        store
            .list_segments(&p.id, None, 1, None)
            .await
            .unwrap()
            .items[0]
            .id
            .clone()
    } else {
        "none".to_string()
    };
    // A message by the owner on the first panel (only its author may edit or delete it).
    let (message, _) = store
        .create_message(
            &sb.id,
            &owner,
            &ekonte_store::messages::NewMessage {
                panel_id: Some(a.id.clone()),
                body: "Look here".into(),
                annotation: json!([]),
                ..Default::default()
            },
        )
        .await
        .unwrap();
    let read_secret = format!("read-{n}-{}", p.id);
    store
        .create_token(
            &owner,
            &name("read"),
            &hash_token(&read_secret),
            TokenScope::Read,
            std::slice::from_ref(&p.id),
        )
        .await
        .unwrap();
    let vars = HashMap::from([
        ("project", p.id),
        ("storyboard", sb.id),
        ("panel", a.id),
        ("panel2", b.id),
        ("character", c.id),
        ("clip", clip.id),
        ("status", extra.id),
        ("wip", statuses[1].id.clone()),
        ("member", people.member_id.clone()),
        ("outsider_email", people.outsider_email.clone()),
        ("token", doomed.id),
        ("job", job.id),
        ("motion_clip", stored[0].id.clone()),
        ("motion_clip2", stored[1].id.clone()),
        ("variation", variation.id),
        ("segment", segment),
        ("unique", n.to_string()),
        ("message", message.id),
    ]);
    (vars, people.owner.with_auth(Auth::Bearer(read_secret)))
}

/// Unlabelled strokes of the standard body standing 4 m in front of the panel camera.
fn stick_figure() -> Value {
    use ekonte_motion::{Part, Skeleton};
    let j = Skeleton::standard().rest_positions();
    let f = 360.0 / (20.0f64).to_radians().tan();
    let project =
        |p: nalgebra::Vector3<f64>| [640.0 + f * p.x / 4.0, 360.0 - f * (p.y - 0.1) / 4.0];
    let strokes: Vec<Value> = Part::ALL
        .iter()
        .map(|p| {
            let (a, b) = p.joints();
            json!({"points": [project(j.get(a)), project(j.get(b))]})
        })
        .collect();
    Value::Array(strokes)
}

/// A short motion on the standard body: the arms swing (by `amplitude`) and the body turns.
fn small_clip(amplitude: f64) -> ekonte_motion::Clip {
    use ekonte_motion::{Joint, Pose, Skeleton};
    use nalgebra::{UnitQuaternion, Vector3};
    let poses = (0..60)
        .map(|i| {
            let t = i as f64 / 10.0;
            let mut p = Pose::rest();
            p.root = Vector3::new(0.0, 0.95, 0.02 * i as f64);
            p.rotations[Joint::Pelvis.index()] =
                UnitQuaternion::from_euler_angles(0.0, 0.3 * t.sin(), 0.0);
            p.rotations[Joint::ShoulderL.index()] =
                UnitQuaternion::from_euler_angles(0.0, 0.0, -1.2 + 0.5 * amplitude * t.sin());
            p.rotations[Joint::ShoulderR.index()] =
                UnitQuaternion::from_euler_angles(0.0, 0.0, 1.2 + 0.5 * amplitude * t.cos());
            p.rotations[Joint::HipL.index()] =
                UnitQuaternion::from_euler_angles(0.4 * t.sin(), 0.0, 0.0);
            p
        })
        .collect();
    ekonte_motion::Clip {
        name: "swing".into(),
        label: ekonte_motion::Label::new("swing", None),
        fps: 30.0,
        skeleton: Skeleton::standard(),
        poses,
    }
}

fn fill(template: &str, vars: &HashMap<&'static str, String>) -> String {
    let mut s = template.to_string();
    for (k, v) in vars {
        s = s.replace(&format!("{{{k}}}"), v);
    }
    s
}

async fn people(app: &TestApp) -> People {
    let owner = Client::register(app, "owner@example.com", "Owner").await;
    let editor = Client::register(app, "editor@example.com", "Editor").await;
    let viewer = Client::register(app, "viewer@example.com", "Viewer").await;
    let stranger = Client::register(app, "stranger@example.com", "Stranger").await;
    let member = Client::register(app, "member@example.com", "Member").await;
    Client::register(app, "outsider@example.com", "Outsider").await;
    Client::register(app, "login@example.com", "Login").await;
    let own = owner
        .post("/api/v1/projects", json!({"name": "Elsewhere"}))
        .await
        .field("id");
    let t = owner
        .post(
            "/api/v1/tokens",
            json!({"name": "elsewhere", "scope": "write", "projects": [own]}),
        )
        .await;
    let elsewhere = owner.with_auth(Auth::Bearer(t.body["secret"].as_str().unwrap().to_string()));
    People {
        owner,
        editor,
        viewer,
        stranger,
        elsewhere,
        member_id: member.user_id.unwrap(),
        outsider_email: "outsider@example.com".into(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_route_checks_who_is_asking() {
    // The table covers exactly the documented routes.
    let doc = serde_json::to_value(ekonte_server::api_doc()).unwrap();
    let mut documented = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in item.as_object().unwrap().keys() {
            if ["get", "post", "put", "patch", "delete"].contains(&method.as_str()) {
                documented.insert((
                    method.to_uppercase(),
                    path.replace("{project_id}", "{project}"),
                ));
            }
        }
    }
    let normalise = |p: &str| {
        let mut out = String::new();
        let mut depth = 0;
        for ch in p.chars() {
            match ch {
                '{' => {
                    depth += 1;
                    out.push_str("{}");
                }
                '}' => depth -= 1,
                c if depth == 0 => out.push(c),
                _ => {}
            }
        }
        out
    };
    let documented: BTreeSet<_> = documented
        .into_iter()
        .map(|(m, p)| (m, normalise(&p)))
        .collect();
    let tabled: BTreeSet<_> = TABLE
        .iter()
        .map(|(m, p, _, _)| (m.to_string(), normalise(p.split('?').next().unwrap_or(p))))
        .collect();
    assert_eq!(
        documented, tabled,
        "the authorisation table and the routes differ"
    );

    // The backends' tables are checked side by side, each on a thread of its own.
    let apps = spawn_apps().await;
    let failures = futures::future::join_all(apps.iter().map(every_cell)).await;
    for (app, failures) in apps.iter().zip(failures) {
        assert!(
            failures.is_empty(),
            "{}: {} cells differ:\n{}",
            app.backend,
            failures.len(),
            failures.join("\n")
        );
    }
}

/// Every cell of the table on one app: what differs from the table, a line a cell.
async fn every_cell(app: &TestApp) -> Vec<String> {
    let people = people(app).await;
    // Every cell has rows of its own, so cells run a few at a time.
    let cells = TABLE.iter().flat_map(|(method, path, body, expected)| {
        PRINCIPALS
            .iter()
            .enumerate()
            .map(move |(i, who)| (*method, *path, *body, expected[i], *who))
    });
    futures::stream::iter(cells.enumerate())
        .map(|(n, (method, path, body, expected, who))| {
            let people = &people;
            async move { cell(app, people, n + 1, method, path, body, expected, who).await }
        })
        .buffer_unordered(6)
        .filter_map(|failure| async move { failure })
        .collect()
        .await
}

/// One cell of the table: fresh rows, the request as `who`, and what differs from `expected`.
#[allow(clippy::too_many_arguments)]
async fn cell(
    app: &TestApp,
    people: &People,
    n: usize,
    method: &str,
    path: &str,
    body: &str,
    expected: u16,
    who: &str,
) -> Option<String> {
    let (vars, read_token) = fixture(
        &app.store,
        people,
        n,
        ["segments", "pose/", "motion"]
            .iter()
            .any(|k| path.contains(k)),
    )
    .await;
    let mut client = match who {
        "anonymous" => Client::anonymous(app),
        "non-member" => people.stranger.clone(),
        "viewer" => people.viewer.clone(),
        "editor" => people.editor.clone(),
        "owner" => people.owner.clone(),
        "token-elsewhere" => people.elsewhere.clone(),
        _ => read_token,
    };
    // Signing out ends the session: do it on a session of its own.
    if path == "/api/v1/auth/logout" {
        if let Auth::Session { .. } = client.auth {
            let email = format!(
                "{}@example.com",
                if who == "non-member" { "stranger" } else { who }
            );
            client = Client::login(app, &email, "password123")
                .await
                .unwrap_or_else(|r| panic!("{}", r.body));
        }
    }
    let method = Method::from_bytes(method.as_bytes()).unwrap();
    let r = if body == "multipart" {
        let bvh = ekonte_motion::retarget::clip_to_bvh(&small_clip(1.0)).to_bvh_string();
        client.send_file(&fill(path, &vars), "swing.bvh", bvh).await
    } else if body == "sketch" || body == "sketches" {
        let mut sketch = json!({"width": 1280, "height": 720, "strokes": stick_figure()});
        if body == "sketches" {
            sketch = json!({ "sketches": [sketch] });
        }
        client
            .send(method.clone(), &fill(path, &vars), Some(sketch))
            .await
    } else {
        let body: Option<Value> =
            (!body.is_empty()).then(|| serde_json::from_str(&fill(body, &vars)).unwrap());
        client.send(method.clone(), &fill(path, &vars), body).await
    };
    assert_ne!(
        r.status.as_u16(),
        500,
        "{} {method} {path} as {who}: {}",
        app.backend,
        r.body
    );
    let failure = (r.status.as_u16() != expected).then(|| {
        format!(
            "{method} {path} as {who}: expected {expected}, got {} {}",
            r.status.as_u16(),
            r.body
        )
    });
    if r.status.is_client_error() {
        assert!(
            r.body["error"]["code"].is_string(),
            "{method} {path} as {who}: error shape: {}",
            r.body
        );
    }
    failure
}
