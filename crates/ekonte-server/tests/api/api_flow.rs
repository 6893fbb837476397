//! The foundation's acceptance flow, on every backend: two people, a project, a storyboard with
//! panels that reorder, roles that hold, tokens that are limited, and bad input that is refused
//! with a message naming the field, never a 500.

use crate::common::{expect, spawn_apps, Auth, Client};
use reqwest::Method;
use serde_json::json;

#[tokio::test]
async fn two_people_share_a_storyboard() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let bob = Client::register(&app, "bob@example.com", "Bob").await;
        let eve = Client::register(&app, "eve@example.com", "Eve").await;

        let p = ann
            .post("/api/v1/projects", json!({"name": "Short film"}))
            .await;
        expect(&p, 201, b);
        assert_eq!(p.body["fps"], 24);
        assert_eq!(p.body["role"], "owner");
        let pid = p.field("id");
        let sb = ann
            .post(
                &format!("/api/v1/projects/{pid}/storyboards"),
                json!({"title": "Sequence 1"}),
            )
            .await;
        expect(&sb, 201, b);
        let sid = sb.field("id");
        let mut panels = Vec::new();
        for i in 0..3 {
            let r = ann
                .post(
                    &format!("/api/v1/storyboards/{sid}/panels"),
                    json!({"dialogue": format!("panel {i}")}),
                )
                .await;
            expect(&r, 201, b);
            panels.push(r.field("id"));
        }
        // Move the last panel to the front.
        let r = ann
            .post(
                &format!("/api/v1/panels/{}/move", panels[2]),
                json!({"before": panels[0]}),
            )
            .await;
        expect(&r, 200, b);
        let order = |c: Client, sid: String| async move {
            let r = c.get(&format!("/api/v1/storyboards/{sid}/panels")).await;
            r.body["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["id"].as_str().unwrap().to_string())
                .collect::<Vec<_>>()
        };
        assert_eq!(
            order(ann.clone(), sid.clone()).await,
            [panels[2].clone(), panels[0].clone(), panels[1].clone()],
            "{b}"
        );

        // Bob as viewer: reads, cannot write.
        // The address is matched whatever its case.
        ann.add_member(&pid, "BOB@example.com", "viewer").await;
        assert_eq!(order(bob.clone(), sid.clone()).await.len(), 3);
        let r = bob
            .post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
            .await;
        expect(&r, 403, b);
        assert_eq!(r.body["error"]["code"], "forbidden");
        expect(
            &bob.patch(
                &format!("/api/v1/panels/{}", panels[0]),
                json!({"notes": "mine"}),
            )
            .await,
            403,
            b,
        );

        // A stranger sees nothing, not even that it exists: the same 404 as a made-up id.
        let stranger = eve.get(&format!("/api/v1/projects/{pid}")).await;
        expect(&stranger, 404, b);
        let made_up = eve
            .get("/api/v1/projects/00000000-0000-0000-0000-000000000000")
            .await;
        assert_eq!(stranger.body, made_up.body);
        expect(
            &eve.get(&format!("/api/v1/storyboards/{sid}/panels")).await,
            404,
            b,
        );
        expect(
            &eve.get(&format!("/api/v1/panels/{}", panels[1])).await,
            404,
            b,
        );

        // A read-only token lists but cannot create; it is shown once and stored hashed.
        let t = ann
            .post(
                "/api/v1/tokens",
                json!({"name": "pipeline", "scope": "read", "projects": [pid]}),
            )
            .await;
        expect(&t, 201, b);
        let secret = t.field("secret");
        let tok = ann.with_auth(Auth::Bearer(secret.clone()));
        let listed = tok.get(&format!("/api/v1/storyboards/{sid}/panels")).await;
        expect(&listed, 200, b);
        expect(
            &tok.post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
                .await,
            403,
            b,
        );
        let listing = ann.get("/api/v1/tokens").await;
        assert!(
            !listing.body.to_string().contains(&secret),
            "the secret is never shown again"
        );
        // Revoked, it no longer works.
        expect(
            &ann.delete(&format!(
                "/api/v1/tokens/{}",
                t.body["token"]["id"].as_str().unwrap()
            ))
            .await,
            204,
            b,
        );
        expect(
            &tok.get(&format!("/api/v1/storyboards/{sid}/panels")).await,
            401,
            b,
        );

        // Bad input: each a 4xx naming the field.
        let path = format!("/api/v1/storyboards/{sid}/panels");
        let r = ann.send_text(Method::POST, &path, "{\"dialogue\": ").await;
        expect(&r, 400, b);
        assert!(r.body["error"]["message"]
            .as_str()
            .unwrap()
            .contains("not valid JSON"));
        let r = ann
            .post(&format!("/api/v1/projects/{pid}/storyboards"), json!({}))
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "title");
        let r = ann.post(&path, json!({"duration_frames": "long"})).await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "duration_frames");
        let r = ann
            .send_text(
                Method::POST,
                &path,
                r#"{"camera": {"position": [0, 1, NaN]}}"#,
            )
            .await;
        expect(&r, 422, b);
        assert!(
            r.body["error"]["details"]["field"]
                .as_str()
                .unwrap()
                .starts_with("camera"),
            "{}",
            r.body
        );
        let r = ann.post(&path, json!({"duration_frames": 0})).await;
        expect(&r, 422, b);
        assert!(r.body["error"]["message"]
            .as_str()
            .unwrap()
            .contains("between 1 and"));
        let huge = format!("{{\"title\": \"{}\"}}", "x".repeat(10 * 1024 * 1024));
        let r = ann
            .send_text(
                Method::POST,
                &format!("/api/v1/projects/{pid}/storyboards"),
                &huge,
            )
            .await;
        expect(&r, 413, b);
        let r = ann
            .send_text(
                Method::POST,
                &format!("/api/v1/projects/{pid}/storyboards"),
                &format!("{{\"title\": \"{}\"}}", "x".repeat(300)),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "title");
        let r = ann
            .post(&path, json!({"dialogue": "hi", "colour": "red"}))
            .await;
        expect(&r, 422, b);
        let r = ann.get(&format!("{path}?limit=0")).await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "limit");
        let r = ann.get(&format!("{path}?cursor=zz")).await;
        expect(&r, 422, b);
        // Strokes: a NaN-free but unknown part, and a point with one number.
        let c = ann
            .post(
                &format!("/api/v1/projects/{pid}/characters"),
                json!({"name": "Hero", "color": "#e4572e"}),
            )
            .await;
        expect(&c, 201, b);
        let cid = c.field("id");
        let fig = format!("/api/v1/panels/{}/figures/{cid}", panels[0]);
        let r = ann
            .put(
                &fig,
                json!({"strokes": [{"points": [[1, 2], [3, 4]], "part": "tail"}]}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "strokes[0].part");
        let r = ann.put(&fig, json!({"strokes": [{"points": [[1]]}]})).await;
        expect(&r, 422, b);
        let r = ann
            .put(
                &fig,
                json!({"strokes": [{"points": [[1, 2, 0.5], [3, 4, 0.7]], "part": "torso"}]}),
            )
            .await;
        expect(&r, 200, b);
        assert_eq!(r.body["strokes"][0]["points"][0][2], 0.5);

        // CSRF: a session without the header cannot write.
        if let Auth::Session { cookie, .. } = &ann.auth {
            let no_csrf = ann.with_auth(Auth::Session {
                cookie: cookie.clone(),
                csrf: "wrong".into(),
            });
            let r = no_csrf
                .post(
                    &format!("/api/v1/projects/{pid}/storyboards"),
                    json!({"title": "x"}),
                )
                .await;
            expect(&r, 403, b);
            assert!(r.body["error"]["message"]
                .as_str()
                .unwrap()
                .contains("CSRF"));
            expect(
                &no_csrf.get(&format!("/api/v1/projects/{pid}")).await,
                200,
                b,
            );
        }

        // Nothing above answered 500; the server still answers.
        expect(&Client::anonymous(&app).get("/healthz").await, 200, b);
    }
}

#[tokio::test]
async fn sign_in_out_password_and_throttling() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        expect(&ann.get("/api/v1/auth/me").await, 200, b);
        let again = Client::register_err(&app, "ANN@example.com").await;
        expect(&again, 409, b);

        let second = Client::login(&app, "ann@example.com", "password123")
            .await
            .unwrap_or_else(|r| panic!("{b}: {}", r.body));
        // Wrong password, unknown account: the same answer.
        let wrong = Client::login(&app, "ann@example.com", "nope-nope")
            .await
            .err()
            .unwrap();
        let unknown = Client::login(&app, "zed@example.com", "nope-nope")
            .await
            .err()
            .unwrap();
        assert_eq!((wrong.status.as_u16(), unknown.status.as_u16()), (401, 401));
        assert_eq!(wrong.body, unknown.body);

        // Change password: the old one stops working and other sessions end.
        let r = ann
            .post(
                "/api/v1/auth/password",
                json!({"current_password": "password123", "new_password": "new-password-1"}),
            )
            .await;
        expect(&r, 204, b);
        expect(&second.get("/api/v1/auth/me").await, 401, b);
        expect(&ann.get("/api/v1/auth/me").await, 200, b);
        assert!(Client::login(&app, "ann@example.com", "password123")
            .await
            .is_err());
        let r = ann
            .post(
                "/api/v1/auth/password",
                json!({"current_password": "wrong", "new_password": "new-password-2"}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "current_password");

        // Logout ends the session.
        expect(&ann.post("/api/v1/auth/logout", json!({})).await, 204, b);
        expect(&ann.get("/api/v1/auth/me").await, 401, b);

        // Repeated failures are slowed down, with a Retry-After.
        let mut last = 0;
        for _ in 0..7 {
            last = Client::login(&app, "ann@example.com", "bad-password")
                .await
                .err()
                .unwrap()
                .status
                .as_u16();
        }
        assert_eq!(last, 429, "{b}");
        let r = Client::login(&app, "ann@example.com", "new-password-1")
            .await
            .err()
            .unwrap();
        assert_eq!(r.status.as_u16(), 429, "even the right password waits");
    }
}

#[tokio::test]
async fn members_roles_and_leaving() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let bob = Client::register(&app, "bob@example.com", "Bob").await;
        let pid = ann
            .post("/api/v1/projects", json!({"name": "P", "fps": 30}))
            .await
            .field("id");
        let r = ann
            .post(
                &format!("/api/v1/projects/{pid}/members"),
                json!({"email": "nobody@example.com", "role": "viewer"}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "email");
        ann.add_member(&pid, "bob@example.com", "editor").await;
        let bid = bob.user_id.clone().unwrap();
        let aid = ann.user_id.clone().unwrap();
        // Editors write content but do not manage people.
        expect(
            &bob.post(
                &format!("/api/v1/projects/{pid}/storyboards"),
                json!({"title": "B"}),
            )
            .await,
            201,
            b,
        );
        expect(
            &bob.patch(
                &format!("/api/v1/projects/{pid}/members/{aid}"),
                json!({"role": "viewer"}),
            )
            .await,
            403,
            b,
        );
        // The last owner cannot leave.
        let r = ann
            .delete(&format!("/api/v1/projects/{pid}/members/{aid}"))
            .await;
        expect(&r, 422, b);
        expect(
            &ann.patch(
                &format!("/api/v1/projects/{pid}/members/{bid}"),
                json!({"role": "owner"}),
            )
            .await,
            200,
            b,
        );
        expect(
            &ann.delete(&format!("/api/v1/projects/{pid}/members/{aid}"))
                .await,
            204,
            b,
        );
        expect(&ann.get(&format!("/api/v1/projects/{pid}")).await, 404, b);
        let members = bob.get(&format!("/api/v1/projects/{pid}/members")).await;
        assert_eq!(members.body["items"].as_array().unwrap().len(), 1);

        // Statuses: seeded, editable by owners, and panel status history is kept.
        let st = bob.get(&format!("/api/v1/projects/{pid}/statuses")).await;
        let names: Vec<_> = st.body["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["name"].as_str().unwrap().to_string())
            .collect();
        assert_eq!(
            names,
            ["Todo", "WIP", "Waiting for approval", "Retake", "Done"]
        );
        let wip = st.body["items"][1]["id"].as_str().unwrap().to_string();
        let sid = bob
            .post(
                &format!("/api/v1/projects/{pid}/storyboards"),
                json!({"title": "S"}),
            )
            .await
            .field("id");
        let panel = bob
            .post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
            .await;
        assert_eq!(panel.body["status_id"], st.body["items"][0]["id"]);
        let pnl = panel.field("id");
        expect(
            &bob.put(
                &format!("/api/v1/panels/{pnl}/status"),
                json!({"status_id": wip, "comment": "blocking"}),
            )
            .await,
            200,
            b,
        );
        let hist = bob
            .get(&format!("/api/v1/panels/{pnl}/status-history"))
            .await;
        assert_eq!(hist.body["items"][0]["comment"], "blocking");
        assert_eq!(hist.body["items"][0]["user_id"], bid.as_str());
        let r = bob
            .patch(
                &format!("/api/v1/statuses/{wip}"),
                json!({"color": "#00ff00"}),
            )
            .await;
        expect(&r, 200, b);
        assert_eq!(r.body["color"], "#00ff00");
        let r = bob
            .patch(
                &format!("/api/v1/statuses/{wip}"),
                json!({"color": "green"}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "color");
    }
}
