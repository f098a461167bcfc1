//! The documents that are contracts stay in step: `docs/conventions.md` is the
//! project's shared CONVENTIONS.md (beside the checkout as `../shared/`, where CI
//! and developers have it), and the README stays a user's page.

use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_conventions_copy_matches_the_shared_contract() {
    let shared = root().join("../shared/CONVENTIONS.md");
    let copy = std::fs::read_to_string(root().join("docs/conventions.md")).expect("docs/conventions.md");
    let Ok(contract) = std::fs::read_to_string(&shared) else {
        // A checkout without the shared folder beside it has only the copy.
        assert!(copy.contains("# Conventions"), "docs/conventions.md lost its contents");
        return;
    };
    let body = copy.split_once("\n\n").map_or(copy.as_str(), |(_, rest)| rest);
    assert_eq!(body, contract, "docs/conventions.md differs from {}: copy it again", shared.display());
}

#[test]
fn the_readme_is_a_users_page_without_experiment_history() {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    assert!(readme.lines().count() <= 250, "README.md has {} lines", readme.lines().count());
    for (k, line) in readme.lines().enumerate() {
        let lower = line.to_lowercase();
        let history = lower
            .match_indices("session ")
            .any(|(i, _)| lower[i + "session ".len()..].chars().next().is_some_and(|c| c.is_ascii_digit()));
        assert!(!history, "README.md line {}: {line}", k + 1);
    }
    assert!(readme.contains("cargo run --release -- demo") && readme.contains("cargo test --workspace --release"));
}
