//! The service's forms (`POST /v1/estimate`, `/v1/reshape`): any fields either read
//! into a checked request or are refused with a reason, never a panic.
//!
//! Input: fields one after another, each `[name length: u8][name][value length:
//! u16 LE][value]` (truncated at the end of the input).
#![no_main]
use bodyshape_fuzz as _;
use bodyshape_serve::form::Form;
use bodyshape_serve::requests::{ESTIMATE_FIELDS, RESHAPE_FIELDS, estimate_request, reshape_request};
use libfuzzer_sys::fuzz_target;

fn fields(mut data: &[u8]) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    while let Some((&n, rest)) = data.split_first() {
        let (name, rest) = rest.split_at(usize::from(n).min(rest.len()));
        let len = match rest {
            [a, b, ..] => usize::from(u16::from_le_bytes([*a, *b])),
            _ => 0,
        };
        let rest = rest.get(2..).unwrap_or(&[]);
        let (value, rest) = rest.split_at(len.min(rest.len()));
        out.push((String::from_utf8_lossy(name).into_owned(), value.to_vec()));
        data = rest;
    }
    out
}

fuzz_target!(|data: &[u8]| {
    let fields = fields(data);
    if let Ok(form) = Form::from_fields(fields.clone(), &ESTIMATE_FIELDS, Some("view_"))
        && let Ok((inputs, options)) = estimate_request(&form, 1 << 22)
    {
        assert!(!inputs.is_empty(), "a request has a picture");
        assert!(options.density_kg_per_l > 0.0 && options.density_kg_per_l.is_finite());
    }
    if let Ok(form) = Form::from_fields(fields, &RESHAPE_FIELDS, None)
        && let Ok(request) = reshape_request(&form, 1 << 22)
    {
        assert!(request.change != bodyshape_reshape::Change::default(), "a reshape changes something");
    }
});
