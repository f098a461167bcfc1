//! The bounded queue: at most `workers` fits run at once and `queue` more wait for
//! one; a call beyond that is refused at once (429), and each call has a time limit.

use crate::errors::{ApiError, Refusal};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use tokio::sync::Semaphore;

/// Admission to the fits.
#[derive(Debug)]
pub(crate) struct Admission {
    workers: Arc<Semaphore>,
    capacity: usize,
    /// Calls admitted and not yet finished (waiting or running).
    admitted: Arc<AtomicUsize>,
    running: Arc<AtomicUsize>,
}

/// One count held (of calls admitted, or of fits running) until dropped.
#[derive(Debug)]
struct Ticket(Arc<AtomicUsize>);

impl Drop for Ticket {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Admission {
    pub(crate) fn new(workers: usize, queue: usize) -> Self {
        Self {
            workers: Arc::new(Semaphore::new(workers)),
            capacity: workers + queue,
            admitted: Arc::new(AtomicUsize::new(0)),
            running: Arc::new(AtomicUsize::new(0)),
        }
    }

    /// Calls waiting for a worker.
    pub(crate) fn waiting(&self) -> usize {
        self.admitted.load(Ordering::SeqCst).saturating_sub(self.running.load(Ordering::SeqCst))
    }

    /// Fits running.
    pub(crate) fn running(&self) -> usize {
        self.running.load(Ordering::SeqCst)
    }

    /// Runs `work` on a blocking thread once a worker is free, within `limit` (waiting
    /// included). Refused with [`Refusal::Busy`] when the queue is full and
    /// [`Refusal::Timeout`] past the limit (the work then still finishes, holding
    /// its worker, and its answer is dropped).
    pub(crate) async fn run<T: Send + 'static>(
        &self,
        limit: Duration,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        let before = self.admitted.fetch_add(1, Ordering::SeqCst);
        let ticket = Ticket(self.admitted.clone());
        if before >= self.capacity {
            return Err(ApiError::new(Refusal::Busy, "the queue is full: try again shortly"));
        }
        let workers = self.workers.clone();
        let running = self.running.clone();
        let job = async move {
            let permit = workers.acquire_owned().await.map_err(|_| ApiError::internal("the workers have stopped"))?;
            running.fetch_add(1, Ordering::SeqCst);
            let counted = Ticket(running);
            // The worker, the count and the ticket are released when the work ends
            // (or unwinds), not when the caller stops waiting.
            let handle = tokio::task::spawn_blocking(move || {
                let _held = (permit, counted, ticket);
                work()
            });
            handle.await.map_err(|_| ApiError::internal("the fit stopped unexpectedly"))
        };
        match tokio::time::timeout(limit, job).await {
            Ok(out) => out,
            Err(_) => Err(ApiError::new(
                Refusal::Timeout,
                format!("no answer within the time limit of {} s", limit.as_secs_f64()),
            )),
        }
    }
}
