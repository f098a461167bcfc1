//! Marker files against the shipped body model: parsed markers name real vertices.
#![no_main]
use bodyshape_fuzz as _;
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fn body() -> &'static bodyshape_body::BodyModel {
    static BODY: OnceLock<bodyshape_body::BodyModel> = OnceLock::new();
    BODY.get_or_init(|| {
        bodyshape_body::BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("assets/ body model")
    })
}

// The body model loads before fuzzing starts: under the sanitizer it takes about a
// second, which libFuzzer would otherwise charge to the first input as a hang.
fuzz_target!(init: { body(); }, |data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(markers) = bodyshape_register::markers::parse(text, body())
    {
        assert!(
            markers
                .iter()
                .all(|m| (m.vertex as usize) < body().vertex_count() && m.point.iter().all(|c| c.is_finite()))
        );
    }
});
