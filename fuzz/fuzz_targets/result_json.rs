//! `result.json` as `weight-change` reads it: parsed numbers are finite and positive.
#![no_main]
use bodyshape_fuzz as _;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(r) = bodyshape_measure::result::parse_result(text)
    {
        assert!(r.height_m > 0.0 && r.volume_l.is_finite() && r.density_kg_per_l > 0.0);
    }
});
