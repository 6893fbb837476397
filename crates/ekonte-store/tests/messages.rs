//! The message board, inbox and outbox through the storage API, on every backend.

use ekonte_store::domain::{Email, Fps, Name, Role, Title};
use ekonte_store::messages::{NewMail, NewMessage, REASON_MENTION, REASON_REPLY};
use ekonte_store::testing::fresh_stores;
use ekonte_store::Store;
use serde_json::json;

async fn user(store: &Store, email: &str, name: &str) -> String {
    store
        .create_user(
            &Email::try_from(email.to_string()).unwrap(),
            &Name::try_from(name).unwrap(),
            "hash",
        )
        .await
        .unwrap()
        .id
}

#[tokio::test]
async fn threads_notify_the_right_people_and_mail_is_marked_sent_once() {
    for (b, store) in fresh_stores().await {
        let ann = user(&store, "ann@example.com", "Ann").await;
        let bob = user(&store, "bob@example.com", "Bob Smith").await;
        let p = store
            .create_project(
                &ann,
                &Name::try_from("P").unwrap(),
                Fps::try_from(24).unwrap(),
            )
            .await
            .unwrap();
        store.add_member(&p.id, &bob, Role::Editor).await.unwrap();
        let sb = store
            .create_storyboard(&p.id, &Title::try_from("S").unwrap())
            .await
            .unwrap();
        // Mentions resolve by name without spaces, e-mail, or e-mail local part; not outsiders.
        let outsider = user(&store, "eve@example.com", "Eve").await;
        let ids = store
            .resolve_mentions(&p.id, "@BobSmith @bob @ann@example.com @eve @ghost")
            .await
            .unwrap();
        assert_eq!(ids, vec![bob.clone(), ann.clone()], "{b}");
        assert!(!ids.contains(&outsider));

        let (root, told) = store
            .create_message(
                &sb.id,
                &ann,
                &NewMessage {
                    body: "hi @bob and me @ann".into(),
                    annotation: json!([]),
                    mentions: vec![bob.clone(), ann.clone()],
                    ..Default::default()
                },
            )
            .await
            .unwrap();
        // The author is never told of their own message.
        assert_eq!(told.len(), 1, "{b}");
        assert_eq!(
            (told[0].user_id.as_str(), told[0].reason),
            (bob.as_str(), REASON_MENTION)
        );
        let (_, told) = store
            .create_message(
                &sb.id,
                &bob,
                &NewMessage {
                    body: "ok".into(),
                    annotation: json!([]),
                    parent_id: Some(root.id.clone()),
                    ..Default::default()
                },
            )
            .await
            .unwrap();
        assert_eq!(
            (told[0].user_id.as_str(), told[0].reason),
            (ann.as_str(), REASON_REPLY)
        );
        assert_eq!(store.unread_count(&bob).await.unwrap(), 1);
        // Someone else's notification ids change nothing.
        let anns = store
            .list_notifications(&ann, false, 10, None)
            .await
            .unwrap();
        assert_eq!(
            store
                .mark_read(&bob, Some(&[anns.items[0].id.clone()]))
                .await
                .unwrap(),
            0
        );
        assert_eq!(store.unread_count(&ann).await.unwrap(), 1, "{b}");

        // An outbox row is sent at most once: after it is marked sent, no attempt starts.
        let mail = store
            .queue_mail(&NewMail {
                project_id: p.id.clone(),
                message_id: Some(root.id.clone()),
                sender_id: Some(ann.clone()),
                recipient_id: Some(bob.clone()),
                to_email: "bob@example.com".into(),
                reason: "sent".into(),
                subject: "s".into(),
                body_text: "t".into(),
                link: "l".into(),
            })
            .await
            .unwrap();
        assert!(store.begin_mail_attempt(&mail.id).await.unwrap().is_some());
        assert!(store.mark_mail_sent(&mail.id).await.unwrap());
        assert!(
            !store.mark_mail_sent(&mail.id).await.unwrap(),
            "{b}: marked twice"
        );
        assert!(store.begin_mail_attempt(&mail.id).await.unwrap().is_none());
        let row = store.outbox_mail(&mail.id).await.unwrap();
        assert_eq!((row.state.as_str(), row.attempts), ("sent", 1));

        // Digests: only `daily` members, once per notification.
        store.update_user(&bob, None, Some("daily")).await.unwrap();
        let first = store.queue_digests(&p.id, "http://x").await.unwrap();
        assert_eq!(first.len(), 1, "{b}");
        assert_eq!(first[0].to_email, "bob@example.com");
        assert!(first[0].body_text.contains("hi @bob and me @ann"));
        assert!(store
            .queue_digests(&p.id, "http://x")
            .await
            .unwrap()
            .is_empty());
    }
}
