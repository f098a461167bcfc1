//! Camera files (`--cameras`): any text either parses into valid cameras or is refused.
#![no_main]
use bodyshape_fuzz as _;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(rig) = bodyshape_synth::Rig::from_json_str(text)
    {
        for (_, cam) in &rig.views {
            assert!(cam.validate().is_ok(), "a parsed camera must be valid");
        }
    }
});
