//! Multipart forms: the fields read into memory (never to disk), pictures checked
//! against the pixel limit from their headers before anything decodes them.

use crate::errors::{ApiError, Refusal};
use axum::extract::Multipart;
use bodyshape_estimate::Picture;

/// One field: its name and its bytes.
#[derive(Debug)]
pub struct Field {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// A form as read.
#[derive(Debug, Default)]
pub struct Form {
    pub fields: Vec<Field>,
}

impl Form {
    /// Reads every field of `multipart` into memory, then [`Form::from_fields`].
    pub(crate) async fn read(
        mut multipart: Multipart,
        allowed: &[&str],
        allowed_prefix: Option<&str>,
    ) -> Result<Self, ApiError> {
        let mut fields = Vec::new();
        loop {
            let field = match multipart.next_field().await {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(e) => return Err(multipart_error(e)),
            };
            let name = field.name().unwrap_or_default().to_string();
            fields.push((name, field.bytes().await.map_err(multipart_error)?.to_vec()));
        }
        Self::from_fields(fields, allowed, allowed_prefix)
    }

    /// The form of `fields` (name, bytes); a field given twice, or a name not in
    /// `allowed` (and not starting with `allowed_prefix` where given), is refused.
    pub fn from_fields(
        fields: Vec<(String, Vec<u8>)>,
        allowed: &[&str],
        allowed_prefix: Option<&str>,
    ) -> Result<Self, ApiError> {
        let mut form = Form::default();
        for (name, bytes) in fields {
            let known = allowed.contains(&name.as_str()) || allowed_prefix.is_some_and(|p| name.starts_with(p));
            if !known {
                let mut names = allowed.join(", ");
                if let Some(p) = allowed_prefix {
                    names.push_str(&format!(", {p}<name>"));
                }
                return Err(ApiError::bad(format!("unknown field '{name}' (the fields are {names})")));
            }
            if form.fields.iter().any(|f| f.name == name) {
                return Err(ApiError::bad(format!("the field '{name}' is given twice")));
            }
            form.fields.push(Field { name, bytes });
        }
        Ok(form)
    }

    /// The bytes of field `name`, if given.
    pub fn bytes(&self, name: &str) -> Option<&[u8]> {
        self.fields.iter().find(|f| f.name == name).map(|f| f.bytes.as_slice())
    }

    /// Field `name` as text, if given.
    pub fn text(&self, name: &str) -> Result<Option<&str>, ApiError> {
        self.bytes(name)
            .map(|b| std::str::from_utf8(b).map(str::trim))
            .transpose()
            .map_err(|_| ApiError::bad(format!("the field '{name}' is not text")))
    }

    /// Field `name` as a finite number, if given (an empty field counts as absent).
    pub fn number(&self, name: &str) -> Result<Option<f64>, ApiError> {
        match self.text(name)? {
            None | Some("") => Ok(None),
            Some(t) => match t.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(ApiError::bad(format!("the field '{name}' must be a number, not '{t}'"))),
            },
        }
    }

    /// Field `name` as a yes/no flag (`true`/`false`, `1`/`0`, `on`); absent: false.
    pub fn flag(&self, name: &str) -> Result<bool, ApiError> {
        match self.text(name)? {
            None | Some("") | Some("false") | Some("0") => Ok(false),
            Some("true") | Some("1") | Some("on") => Ok(true),
            Some(t) => Err(ApiError::bad(format!("the field '{name}' must be true or false, not '{t}'"))),
        }
    }

    /// Field `name` as a picture, checked from its header: a PNG or JPEG of at most
    /// `max_pixels` pixels.
    pub fn picture(&self, name: &str, max_pixels: u64) -> Result<Option<Picture>, ApiError> {
        let Some(bytes) = self.bytes(name) else { return Ok(None) };
        let picture = Picture::from_bytes(name, bytes.to_vec());
        let (w, h) = picture.shown_dimensions().map_err(|e| ApiError::bad(format!("{e:#}")))?;
        if u64::from(w) * u64::from(h) > max_pixels {
            return Err(ApiError::new(
                Refusal::TooLarge,
                format!("{name}: {w}×{h} pixels, over the limit of {max_pixels} pixels for a picture"),
            ));
        }
        Ok(Some(picture))
    }
}

fn multipart_error(e: axum::extract::multipart::MultipartError) -> ApiError {
    if e.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::new(Refusal::TooLarge, format!("the upload is too large: {}", e.body_text()))
    } else {
        ApiError::bad(format!("the form cannot be read: {}", e.body_text()))
    }
}
