//! `bodyshape serve`: the HTTP service and its web page (crates/serve).

use crate::estimate_cmd::ModelFiles;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on (loopback; 0.0.0.0:PORT with --token-file serves other machines).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: std::net::SocketAddr,
    /// Fits that run at once (default: the machine's cores).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Calls that may wait for a worker; more get 429 with Retry-After.
    #[arg(long, default_value_t = 32)]
    pub queue: usize,
    /// File holding the bearer token every /v1 call must carry.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// The most seconds one call may take, waiting included.
    #[arg(long, default_value_t = 60)]
    pub timeout_s: u64,
    /// Seconds results stay retrievable by id; then they are deleted.
    #[arg(long, default_value_t = 600)]
    pub result_ttl_s: u64,
    #[command(flatten)]
    pub models: ModelFiles,
}

pub fn run(args: ServeArgs, body_model: Option<&Path>) -> anyhow::Result<()> {
    let defaults = bodyshape_serve::ServeOptions::default();
    let options = bodyshape_serve::ServeOptions {
        addr: args.addr,
        workers: args.workers.unwrap_or(defaults.workers),
        queue: args.queue,
        request_timeout: Duration::from_secs(args.timeout_s),
        result_ttl: Duration::from_secs(args.result_ttl_s),
        token: args.token_file.as_deref().map(bodyshape_serve::read_token).transpose()?,
        ..defaults
    };
    bodyshape_serve::run(bodyshape_estimate::Estimator::new(args.models.load(body_model)?), options)
}
