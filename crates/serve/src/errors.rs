//! Refusals: each a reason (typed; its name is what `/metrics` counts and the JSON
//! answer carries), an HTTP status and a message in plain words.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

/// Why a call got no answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// A field is missing, unknown or malformed (400).
    BadRequest,
    /// No or a wrong bearer token (401).
    Unauthorized,
    /// The body or a picture is over the size or pixel limit (413).
    TooLarge,
    /// The pictures or cameras cannot be used, or the fit failed (422).
    Unusable,
    /// The fitted body matches a picture poorly: its measurements would be wrong (422).
    PoorFit,
    /// No live result under that id (it expired, was deleted, or never was) (404).
    NotFound,
    /// The queue is full (429, with `Retry-After`).
    Busy,
    /// No answer within the time limit (503).
    Timeout,
    /// Something broke on this side (500).
    Internal,
}

impl Refusal {
    /// Every reason, in the order `/metrics` lists them.
    pub const ALL: [Refusal; 9] = [
        Self::BadRequest,
        Self::Unauthorized,
        Self::TooLarge,
        Self::Unusable,
        Self::PoorFit,
        Self::NotFound,
        Self::Busy,
        Self::Timeout,
        Self::Internal,
    ];

    /// The reason's name in answers and metrics.
    pub fn name(self) -> &'static str {
        match self {
            Self::BadRequest => "bad_request",
            Self::Unauthorized => "unauthorized",
            Self::TooLarge => "too_large",
            Self::Unusable => "unusable",
            Self::PoorFit => "poor_fit",
            Self::NotFound => "not_found",
            Self::Busy => "busy",
            Self::Timeout => "timeout",
            Self::Internal => "internal",
        }
    }

    pub fn status(self) -> StatusCode {
        match self {
            Self::BadRequest => StatusCode::BAD_REQUEST,
            Self::Unauthorized => StatusCode::UNAUTHORIZED,
            Self::TooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            Self::Unusable | Self::PoorFit => StatusCode::UNPROCESSABLE_ENTITY,
            Self::NotFound => StatusCode::NOT_FOUND,
            Self::Busy => StatusCode::TOO_MANY_REQUESTS,
            Self::Timeout => StatusCode::SERVICE_UNAVAILABLE,
            Self::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

/// A refusal with its message: `{"error": {"reason": …, "message": …}}`.
#[derive(Debug)]
pub struct ApiError {
    pub refusal: Refusal,
    pub message: String,
    /// Seconds to wait before trying again (429 only).
    pub retry_after_s: Option<u64>,
}

impl ApiError {
    pub fn new(refusal: Refusal, message: impl Into<String>) -> Self {
        Self { refusal, message: message.into(), retry_after_s: None }
    }

    pub fn bad(message: impl Into<String>) -> Self {
        Self::new(Refusal::BadRequest, message)
    }

    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(Refusal::Internal, message)
    }

    /// An error of the estimate library: a poor fit, or pictures it cannot use (the
    /// message with its causes).
    pub fn of_estimate(e: bodyshape_estimate::EstimateError) -> Self {
        match e {
            bodyshape_estimate::EstimateError::PoorFit { message, .. } => Self::new(Refusal::PoorFit, message),
            bodyshape_estimate::EstimateError::Failed(e) => Self::new(Refusal::Unusable, format!("{e:#}")),
        }
    }

    /// An error of a library call that says what to fix (the message with its causes).
    pub fn unusable(e: anyhow::Error) -> Self {
        Self::new(Refusal::Unusable, format!("{e:#}"))
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::json!({ "error": { "reason": self.refusal.name(), "message": self.message } });
        let mut response = (self.refusal.status(), axum::Json(body)).into_response();
        if let Some(s) = self.retry_after_s {
            response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if self.refusal == Refusal::Unauthorized {
            response.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        response.extensions_mut().insert(self.refusal);
        response
    }
}
