//! Extractors that reject bad input in the API's error shape, naming the field at fault.

use crate::error::ApiError;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use serde::de::DeserializeOwned;

/// Largest JSON body accepted (a panel's strokes fit comfortably).
pub const JSON_LIMIT: usize = 2 * 1024 * 1024;

/// Largest request body of any kind (motion-capture uploads).
pub const UPLOAD_LIMIT: usize = 64 * 1024 * 1024;

/// A JSON body, parsed with the path of any failing field (`camera.fov_y_deg: must be …`).
pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, _state: &S) -> Result<Self, Self::Rejection> {
        // JSON bodies have their own limit, below the router's (which is sized for uploads).
        let bytes = axum::body::to_bytes(req.into_body(), JSON_LIMIT)
            .await
            .map_err(|e| {
                let too_large = std::error::Error::source(&e)
                    .is_some_and(|s| s.is::<http_body_util::LengthLimitError>());
                if too_large {
                    ApiError::TooLarge(JSON_LIMIT)
                } else {
                    ApiError::BadRequest(format!("could not read the request body: {e}"))
                }
            })?;
        parse_json(&bytes).map(ApiJson)
    }
}

/// Parses JSON, turning serde's error into a field-level API error.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(ApiError::BadRequest(
            "the request body is empty; send a JSON object".into(),
        ));
    }
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    match serde_path_to_error::deserialize::<_, T>(de) {
        Ok(v) => Ok(v),
        Err(err) => {
            let path = err.path().to_string();
            let inner = err.into_inner();
            use serde_json::error::Category;
            match inner.classify() {
                // A syntax error inside a named field's value (NaN, a bare word) is that field's
                // fault; anywhere else, or a body cut short, the body is simply not JSON.
                Category::Eof => Err(ApiError::BadRequest(format!(
                    "the request body is not valid JSON: {inner}"
                ))),
                Category::Syntax if path == "." || path.contains('?') => Err(ApiError::BadRequest(
                    format!("the request body is not valid JSON: {inner}"),
                )),
                _ => {
                    // serde appends " at line L column C"; the field path says more.
                    let msg = inner.to_string();
                    let msg = msg.split(" at line ").next().unwrap_or(&msg).to_string();
                    let field = if path == "." {
                        missing_field(&msg).unwrap_or("body".into())
                    } else {
                        path
                    };
                    let msg = if matches!(inner.classify(), Category::Syntax)
                        && msg.contains("expected value")
                    {
                        "is not a valid JSON value (NaN and Infinity are not numbers in JSON)"
                            .to_string()
                    } else {
                        msg
                    };
                    Err(ApiError::invalid(field, msg))
                }
            }
        }
    }
}

fn missing_field(msg: &str) -> Option<String> {
    let rest = msg.strip_prefix("missing field `")?;
    Some(rest.split('`').next()?.to_string())
}

/// A query string, rejected in the API's error shape.
pub struct ApiQuery<T>(pub T);

impl<S, T> FromRequestParts<S> for ApiQuery<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let q = parts.uri.query().unwrap_or("");
        serde_urlencoded_path(q).map(ApiQuery)
    }
}

fn serde_urlencoded_path<T: DeserializeOwned>(q: &str) -> Result<T, ApiError> {
    axum::extract::Query::<T>::try_from_uri(
        &format!("/?{q}")
            .parse()
            .map_err(|_| ApiError::BadRequest("malformed query string".into()))?,
    )
    .map(|axum::extract::Query(v)| v)
    .map_err(|e| ApiError::BadRequest(format!("bad query string: {}", e.body_text())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ekonte_store::domain::Title;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[allow(dead_code)]
    struct Body {
        title: Title,
        inner: Option<Inner>,
    }

    #[derive(Debug, Deserialize)]
    #[allow(dead_code)]
    struct Inner {
        speed: f64,
    }

    fn field_of(body: &str) -> (String, String) {
        match parse_json::<Body>(body.as_bytes()) {
            Err(ApiError::Invalid { field, message }) => (field, message),
            other => panic!("expected a field error, got {other:?}"),
        }
    }

    #[test]
    fn errors_name_the_field() {
        assert!(matches!(
            parse_json::<Body>(b"{not json"),
            Err(ApiError::BadRequest(_))
        ));
        assert!(matches!(
            parse_json::<Body>(b""),
            Err(ApiError::BadRequest(_))
        ));
        assert_eq!(field_of("{}").0, "title");
        assert_eq!(field_of(r#"{"title": 5}"#).0, "title");
        let (f, m) = field_of(r#"{"title": "ok", "inner": {"speed": NaN}}"#);
        assert_eq!(f, "inner.speed");
        assert!(m.contains("NaN"), "{m}");
        let (f, m) = field_of(&format!(r#"{{"title": "{}"}}"#, "x".repeat(300)));
        assert_eq!(f, "title");
        assert!(m.contains("at most 200"), "{m}");
        assert_eq!(
            field_of(r#"{"title": "ok", "inner": {"speed": "fast"}}"#).0,
            "inner.speed"
        );
    }
}
