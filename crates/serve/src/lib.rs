//! `bodyshape serve`: the estimate library over HTTP, and a web page that calls it.
//!
//! Routes ([`Service::router`]; the contract in `openapi.json`, served at `/openapi.json`):
//! - `POST /v1/estimate` (multipart: `front`, `front_bg`, `side`, `side_bg`,
//!   `view_<name>`, `view_<name>_bg`, `cameras`, `height_m`, `focal_px`, `density`)
//!   → `{"id", "result", "files"}`: `result` is `result.json` of CONVENTIONS.md; the
//!   files (meshes, masks, overlays, the report) are kept under the id until it
//!   expires (`GET /v1/results/{id}/{file}`, `DELETE /v1/results/{id}`), or come
//!   inline, base64, with `?inline=true` (then nothing is kept);
//! - `POST /v1/weight-change` (multipart: `before`, `after` as `result.json` files, or
//!   `before_id`, `after_id` of live results; `density`, `force`) → the
//!   `weight-change --json` document;
//! - `POST /v1/reshape` (multipart: `photo`, `mask`, `view`, `cameras` or `focal_px`
//!   with `height_m`, `delta_mass_kg`, `delta_waist_m`, `delta_height_m`, `density`)
//!   → the reshaped photo, PNG;
//! - `GET /healthz`, `GET /metrics` (Prometheus text), `GET /` (the page).
//!
//! Safe by default: loopback unless told otherwise; with a token every `/v1` call
//! needs `Authorization: Bearer <token>`; uploads are capped in bytes and, from each
//! picture's header before it is decoded, in pixels; at most `workers` fits run and
//! `queue` wait (more get 429 with `Retry-After`); each call has a time limit;
//! pictures stay in memory; results expire and are deleted; ids are 128-bit random;
//! the log names the route, status and latency only.

mod admission;
mod errors;
pub mod form;
mod metrics;
mod page;
pub mod requests;
mod routes;
mod store;

use anyhow::{Context, Result, bail};
use bodyshape_estimate::Estimator;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

pub use errors::{ApiError, Refusal};

/// How the service runs.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// Where it listens. Default 127.0.0.1:8080 (loopback only).
    pub addr: SocketAddr,
    /// Fits that run at once. Default: the machine's cores.
    pub workers: usize,
    /// Calls that may wait for a worker; more are refused with 429. Default 32.
    pub queue: usize,
    /// The most one call may take, waiting included. Default 60 s.
    pub request_timeout: Duration,
    /// How long results are kept for retrieval by id. Default 10 min.
    pub result_ttl: Duration,
    /// The bearer token every `/v1` call must carry; None: no token asked for.
    pub token: Option<String>,
    /// The largest request body (bytes). Default 64 MiB.
    pub max_upload_bytes: usize,
    /// The most pixels one picture may have, read from its header. Default 40 M.
    pub max_pixels: u64,
}

impl Default for ServeOptions {
    fn default() -> Self {
        Self {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            workers: std::thread::available_parallelism().map_or(1, |n| n.get()),
            queue: 32,
            request_timeout: Duration::from_secs(60),
            result_ttl: Duration::from_secs(600),
            token: None,
            max_upload_bytes: 64 << 20,
            max_pixels: 40_000_000,
        }
    }
}

impl ServeOptions {
    /// Checks the numbers: at least one worker, a positive time limit and TTL.
    pub fn check(&self) -> Result<()> {
        if self.workers == 0 {
            bail!("--workers 0: at least one worker is needed");
        }
        if self.request_timeout.is_zero() || self.result_ttl.is_zero() {
            bail!("the request time limit and the result lifetime must be positive");
        }
        if self.token.as_deref().is_some_and(|t| t.is_empty() || t.chars().any(char::is_whitespace)) {
            bail!("the token must be one word with no spaces");
        }
        Ok(())
    }
}

/// Reads a bearer token from `path`: its text, trimmed; refused when empty.
pub fn read_token(path: &std::path::Path) -> Result<String> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read the token file {}", path.display()))?;
    let token = text.trim().to_string();
    if token.is_empty() || token.chars().any(char::is_whitespace) {
        bail!("{}: the token file must hold one word (no spaces)", path.display());
    }
    Ok(token)
}

/// What every handler shares.
#[derive(Debug)]
pub(crate) struct Shared {
    pub estimator: Estimator,
    pub options: ServeOptions,
    pub admission: admission::Admission,
    pub store: store::Store,
    pub metrics: metrics::Metrics,
}

/// The service: the estimator, its options, the queue, the live results and the
/// counters.
#[derive(Clone, Debug)]
pub struct Service(Arc<Shared>);

impl Service {
    /// The service of `estimator` with `options` (checked).
    pub fn new(estimator: Estimator, options: ServeOptions) -> Result<Self> {
        options.check()?;
        Ok(Self(Arc::new(Shared {
            admission: admission::Admission::new(options.workers, options.queue),
            store: store::Store::new(options.result_ttl),
            metrics: metrics::Metrics::default(),
            estimator,
            options,
        })))
    }

    /// Its routes.
    pub fn router(&self) -> axum::Router {
        routes::router(self.0.clone())
    }

    /// Serves on `listener` until Ctrl-C (or SIGTERM), deleting expired results
    /// every few seconds.
    pub async fn serve(&self, listener: tokio::net::TcpListener) -> Result<()> {
        let shared = self.0.clone();
        let sweeper = tokio::spawn(async move {
            let every = (shared.options.result_ttl / 10).clamp(Duration::from_millis(100), Duration::from_secs(10));
            loop {
                tokio::time::sleep(every).await;
                shared.store.sweep();
            }
        });
        let served = axum::serve(listener, self.router()).with_graceful_shutdown(shutdown()).await;
        sweeper.abort();
        served.context("the server stopped")
    }
}

async fn shutdown() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

/// Runs the service (blocking): binds `options.addr`, prints
/// `listening on http://ADDR` to stdout, and serves until stopped.
pub fn run(estimator: Estimator, options: ServeOptions) -> Result<()> {
    let service = Service::new(estimator, options)?;
    let options = &service.0.options;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(options.addr)
            .await
            .with_context(|| format!("cannot listen on {}", options.addr))?;
        let addr = listener.local_addr().context("no local address")?;
        if !addr.ip().is_loopback() && options.token.is_none() {
            eprintln!("warning: listening on {addr}, beyond this machine, with no --token-file: anyone who reaches it can use it");
        }
        println!("listening on http://{addr}");
        service.serve(listener).await
    })
}
