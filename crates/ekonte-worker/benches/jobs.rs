//! Job throughput: no-op jobs per second through the full claim–run–complete cycle, for 1, 2 and
//! 4 workers, on SQLite and (when `EKONTE_TEST_POSTGRES_URL` is set) PostgreSQL.
//!
//! `cargo bench -p ekonte-worker --bench jobs`

use ekonte_store::jobs::NewJob;
use ekonte_store::Store;
use ekonte_worker::{Pool, WorkerConfig};
use std::time::{Duration, Instant};

const JOBS: usize = 2000;

async fn run(url: &str, workers: usize) -> f64 {
    let store = Store::connect(url).await.expect("connect");
    for _ in 0..JOBS {
        store
            .enqueue(NewJob::new("noop", serde_json::json!({})))
            .await
            .expect("enqueue");
    }
    let config = WorkerConfig {
        concurrency: workers,
        lease: Duration::from_secs(30),
        poll: Duration::from_millis(5),
        backoff_base: Duration::from_millis(100),
    };
    let start = Instant::now();
    let pool = Pool::start(
        store.clone(),
        ekonte_worker::kinds::registry(Default::default()),
        config,
    );
    loop {
        let done = store
            .job_counts()
            .await
            .expect("counts")
            .iter()
            .find(|(s, _)| s == "succeeded")
            .map_or(0, |(_, n)| *n);
        if done as usize >= JOBS {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let secs = start.elapsed().as_secs_f64();
    pool.shutdown(Duration::from_secs(5)).await;
    store.close().await;
    JOBS as f64 / secs
}

#[tokio::main]
async fn main() {
    println!("no-op jobs through claim → run → complete ({JOBS} jobs per cell)\n");
    println!("| backend | 1 worker | 2 workers | 4 workers |");
    println!("|---|---|---|---|");
    let mut backends = vec![("sqlite", None)];
    if let Ok(admin) = std::env::var("EKONTE_TEST_POSTGRES_URL") {
        backends.push(("postgres", Some(admin)));
    } else {
        eprintln!("EKONTE_TEST_POSTGRES_URL is not set: PostgreSQL row skipped");
    }
    for (name, admin) in backends {
        let mut cells = Vec::new();
        for w in [1, 2, 4] {
            let db = match &admin {
                None => ekonte_store::testing::fresh_sqlite(),
                Some(a) => ekonte_store::testing::fresh_postgres(a).await,
            };
            cells.push(format!("{:.0} jobs/s", run(&db.url, w).await));
        }
        println!("| {name} | {} |", cells.join(" | "));
    }
}
