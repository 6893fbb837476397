//! The daily digest: once a day, at a set hour (UTC), a `mail.digest` job for every project with a
//! member whose mail preference is `daily`. Each job mails those members their unread mentions and
//! replies since their last digest (`Store::queue_digests`), so a digest that runs twice, or on two
//! server processes at once, mails nothing twice.

use chrono::{DateTime, Datelike, Duration as Span, TimeZone, Utc};
use ekonte_store::jobs::NewJob;
use ekonte_store::Store;
use std::time::Duration;

/// The first time at `hour`:00 UTC strictly after `now`.
pub fn next_run(now: DateTime<Utc>, hour: u32) -> DateTime<Utc> {
    let hour = hour.min(23);
    let today = Utc
        .with_ymd_and_hms(now.year(), now.month(), now.day(), hour, 0, 0)
        .single()
        .unwrap_or(now);
    if today > now {
        today
    } else {
        today + Span::days(1)
    }
}

/// Queues today's digest jobs; returns how many projects got one.
pub async fn queue_daily_digests(store: &Store, public_url: &str) -> ekonte_store::Result<usize> {
    let projects = store.projects_with_daily_members().await?;
    for project in &projects {
        store
            .enqueue(
                NewJob::new(
                    "mail.digest",
                    serde_json::json!({ "public_url": public_url }),
                )
                .in_project(project),
            )
            .await?;
    }
    Ok(projects.len())
}

/// Runs the schedule until the task is dropped: sleeps until the next `hour`:00 UTC, then queues
/// the digests (a database error is logged and the next day tried again).
pub fn spawn_schedule(store: Store, public_url: String, hour: u32) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            let now = Utc::now();
            let wait = (next_run(now, hour) - now)
                .to_std()
                .unwrap_or(Duration::from_secs(60));
            tokio::time::sleep(wait).await;
            match queue_daily_digests(&store, &public_url).await {
                Ok(n) => tracing::info!(projects = n, "daily digests queued"),
                Err(e) => tracing::warn!(error = %e, "queuing the daily digests failed"),
            }
            // Past the hour's first second before looking for the next one.
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
    })
}

/// `--digest-hour`: an hour of the day (0–23, UTC), or none for `off`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DigestHour(pub Option<u32>);

impl std::str::FromStr for DigestHour {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        parse_hour(s).map(DigestHour)
    }
}

/// An hour of the day (0–23, UTC) or `off`.
pub fn parse_hour(s: &str) -> Result<Option<u32>, String> {
    match s.trim() {
        "off" | "never" | "" => Ok(None),
        h => match h.parse::<u32>() {
            Ok(n) if n < 24 => Ok(Some(n)),
            _ => Err(format!("`{h}` is not an hour of the day (0–23) or `off`")),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(s: &str) -> DateTime<Utc> {
        DateTime::parse_from_rfc3339(s)
            .map(|d| d.with_timezone(&Utc))
            .expect("a time")
    }

    #[test]
    fn next_run_is_later_today_or_tomorrow() {
        assert_eq!(
            next_run(at("2026-12-12T05:30:00Z"), 7),
            at("2026-12-12T07:00:00Z")
        );
        assert_eq!(
            next_run(at("2026-12-12T07:00:00Z"), 7),
            at("2026-12-13T07:00:00Z")
        );
        assert_eq!(
            next_run(at("2026-12-31T23:59:59Z"), 7),
            at("2027-01-01T07:00:00Z")
        );
        assert_eq!(
            next_run(at("2026-02-28T12:00:00Z"), 0),
            at("2026-03-01T00:00:00Z")
        );
    }

    #[test]
    fn hours_parse_or_say_why_not() {
        assert_eq!(parse_hour("7"), Ok(Some(7)));
        assert_eq!(parse_hour("off"), Ok(None));
        assert!(parse_hour("24").unwrap_err().contains("0–23"));
        assert!(parse_hour("seven").is_err());
    }
}
