//! `bodyshape`: the command line. It parses and validates, wires the crates
//! together and writes outputs atomically; the work is done in the libraries.

mod cli;
mod estimate_cmd;
mod files;
mod learn_cmd;
mod model_cmd;
mod register_cmd;
mod reshape_cmd;
mod serve_cmd;
mod synth_cmd;
mod weight_change_cmd;

use std::process::ExitCode;

fn main() -> ExitCode {
    // SIGINT / SIGTERM: undo the temporaries in flight (outputs are written to a
    // temporary sibling and renamed), say so — and which outputs were already in
    // place, whole, when it came — and exit with 130.
    let _ = ctrlc::set_handler(|| {
        let n = bodyshape_geometry::atomic::clean_up_pending();
        let whole = bodyshape_geometry::atomic::committed();
        let written = if whole.is_empty() {
            String::new()
        } else {
            let names: Vec<String> = whole.iter().map(|p| p.display().to_string()).collect();
            format!("; written whole before the interrupt: {}", names.join(", "))
        };
        eprintln!("error: interrupted; removed {n} unfinished temporary outputs, no partial output is left{written}");
        std::process::exit(130);
    });
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes on one line, skipping a cause that the message before
/// it already spells out (library errors often embed their source's text).
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !line.ends_with(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
    }
    line.replace('\n', " ")
}
