//! `/metrics` in Prometheus' text format: requests by route and status, latency
//! histograms by route, refusals by reason, the queue's depth and the fits running.

use crate::errors::Refusal;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;

/// Upper bounds (s) of the latency histogram's buckets.
const BUCKETS_S: [f64; 12] = [0.005, 0.01, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0, 60.0];

#[derive(Debug, Default)]
struct Latency {
    counts: [u64; BUCKETS_S.len()],
    sum_s: f64,
    count: u64,
}

#[derive(Debug, Default)]
struct Counts {
    requests: BTreeMap<(String, u16), u64>,
    latency: BTreeMap<String, Latency>,
    refusals: BTreeMap<&'static str, u64>,
}

/// The service's counters.
#[derive(Debug, Default)]
pub(crate) struct Metrics {
    counts: Mutex<Counts>,
}

impl Metrics {
    /// Counts one answered call: its route (the matched pattern, never the path with
    /// its id), status, latency and refusal.
    pub(crate) fn record(&self, route: &str, status: u16, seconds: f64, refusal: Option<Refusal>) {
        let Ok(mut c) = self.counts.lock() else { return };
        *c.requests.entry((route.to_string(), status)).or_default() += 1;
        let l = c.latency.entry(route.to_string()).or_default();
        for (k, &b) in BUCKETS_S.iter().enumerate() {
            if seconds <= b {
                l.counts[k] += 1;
            }
        }
        l.sum_s += seconds;
        l.count += 1;
        if let Some(r) = refusal {
            *c.refusals.entry(r.name()).or_default() += 1;
        }
    }

    /// The mean latency (s) of `route`'s answers so far, if any.
    pub(crate) fn mean_latency_s(&self, route: &str) -> Option<f64> {
        let c = self.counts.lock().ok()?;
        c.latency.get(route).filter(|l| l.count > 0).map(|l| l.sum_s / l.count as f64)
    }

    /// The text `/metrics` answers, with the queue's `waiting` and `running` gauges.
    pub(crate) fn render(&self, waiting: usize, running: usize) -> String {
        let mut out = String::new();
        let Ok(c) = self.counts.lock() else { return out };
        let _ = writeln!(out, "# HELP bodyshape_requests_total Calls answered, by route and status.");
        let _ = writeln!(out, "# TYPE bodyshape_requests_total counter");
        for ((route, status), n) in &c.requests {
            let _ = writeln!(out, "bodyshape_requests_total{{route=\"{route}\",status=\"{status}\"}} {n}");
        }
        let _ = writeln!(out, "# HELP bodyshape_request_seconds Latency of answered calls, by route.");
        let _ = writeln!(out, "# TYPE bodyshape_request_seconds histogram");
        for (route, l) in &c.latency {
            for (b, n) in BUCKETS_S.iter().zip(l.counts) {
                let _ = writeln!(out, "bodyshape_request_seconds_bucket{{route=\"{route}\",le=\"{b}\"}} {n}");
            }
            let _ = writeln!(out, "bodyshape_request_seconds_bucket{{route=\"{route}\",le=\"+Inf\"}} {}", l.count);
            let _ = writeln!(out, "bodyshape_request_seconds_sum{{route=\"{route}\"}} {}", l.sum_s);
            let _ = writeln!(out, "bodyshape_request_seconds_count{{route=\"{route}\"}} {}", l.count);
        }
        let _ = writeln!(out, "# HELP bodyshape_refusals_total Calls refused, by reason.");
        let _ = writeln!(out, "# TYPE bodyshape_refusals_total counter");
        for r in Refusal::ALL {
            let n = c.refusals.get(r.name()).copied().unwrap_or(0);
            let _ = writeln!(out, "bodyshape_refusals_total{{reason=\"{}\"}} {n}", r.name());
        }
        let _ = writeln!(out, "# HELP bodyshape_queue_depth Calls waiting for a worker.");
        let _ = writeln!(out, "# TYPE bodyshape_queue_depth gauge");
        let _ = writeln!(out, "bodyshape_queue_depth {waiting}");
        let _ = writeln!(out, "# HELP bodyshape_fits_running Fits running now.");
        let _ = writeln!(out, "# TYPE bodyshape_fits_running gauge");
        let _ = writeln!(out, "bodyshape_fits_running {running}");
        out
    }
}
