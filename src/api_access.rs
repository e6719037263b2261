//! Who may use the HTTP API (pure): bearer tokens in two scopes, `read` (REST
//! and the WebSocket stream) and `admin` (writes: `POST /api/v1/hits`), the
//! `[api]` config table, and the CORS origins browsers may call from. The axum
//! middleware around it is `publish::access`.

use serde::Deserialize;

/// What a request needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Scope {
    /// No token: `/healthz`, `/readyz`, `/api/v1/openapi.json`.
    Open,
    /// Reading vessels, sensors, tracks and the stream.
    Read,
    /// Writing: uploading hits.
    Admin,
}

/// Why a request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Denied {
    /// No token, or one the daemon does not know: 401.
    #[error("missing or unknown bearer token")]
    Unauthorized,
    /// A known token of too small a scope: 403.
    #[error("token lacks the scope this route needs")]
    Forbidden,
}

impl Denied {
    /// A fixed label for metrics.
    #[must_use]
    pub fn reason(self) -> &'static str {
        match self {
            Self::Unauthorized => "unauthorized",
            Self::Forbidden => "forbidden",
        }
    }
}

/// Shortest accepted token, bytes: long enough not to be guessed.
pub const MIN_TOKEN_BYTES: usize = 16;

/// `[api]` as written.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawApi {
    /// Tokens of the read scope. Empty: reading needs no token.
    pub read_tokens: Vec<String>,
    /// Tokens of the admin scope (they may read too). Empty: no admin access.
    pub admin_tokens: Vec<String>,
    /// Web origins allowed by CORS (`https://vts.example.org`). Empty: none.
    pub cors_allowed_origins: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ApiConfigError {
    #[error("api.{key}: a token is shorter than {MIN_TOKEN_BYTES} bytes or holds whitespace")]
    WeakToken { key: &'static str },
    #[error("api.cors_allowed_origins: {0:?} is not an origin (scheme://host[:port])")]
    BadOrigin(String),
}

/// `[api]`, validated.
#[derive(Clone, Default, PartialEq, Eq)]
pub struct ApiConfig {
    pub read_tokens: Vec<String>,
    pub admin_tokens: Vec<String>,
    pub cors_allowed_origins: Vec<String>,
}

impl std::fmt::Debug for ApiConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ApiConfig")
            .field("read_tokens", &self.read_tokens.len())
            .field("admin_tokens", &self.admin_tokens.len())
            .field("cors_allowed_origins", &self.cors_allowed_origins)
            .finish()
    }
}

fn is_origin(s: &str) -> bool {
    let Some((scheme, rest)) = s.split_once("://") else {
        return false;
    };
    matches!(scheme, "http" | "https")
        && !rest.is_empty()
        && !rest.contains('/')
        && rest
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-.:[]".contains(&b))
}

impl ApiConfig {
    pub fn validate(raw: &RawApi) -> Result<Self, ApiConfigError> {
        for (key, tokens) in [
            ("read_tokens", &raw.read_tokens),
            ("admin_tokens", &raw.admin_tokens),
        ] {
            if tokens
                .iter()
                .any(|t| t.len() < MIN_TOKEN_BYTES || t.bytes().any(|b| b.is_ascii_whitespace()))
            {
                return Err(ApiConfigError::WeakToken { key });
            }
        }
        if let Some(bad) = raw.cors_allowed_origins.iter().find(|o| !is_origin(o)) {
            return Err(ApiConfigError::BadOrigin(bad.clone()));
        }
        Ok(Self {
            read_tokens: raw.read_tokens.clone(),
            admin_tokens: raw.admin_tokens.clone(),
            cors_allowed_origins: raw.cors_allowed_origins.clone(),
        })
    }

    /// Whether reading needs no token.
    #[must_use]
    pub fn read_is_open(&self) -> bool {
        self.read_tokens.is_empty()
    }

    /// Checks a request's bearer token (if any) against the scope it needs.
    pub fn check(&self, needed: Scope, token: Option<&str>) -> Result<(), Denied> {
        let is_admin = token.is_some_and(|t| contains(&self.admin_tokens, t));
        let is_reader = token.is_some_and(|t| contains(&self.read_tokens, t));
        match needed {
            Scope::Open => Ok(()),
            Scope::Read if self.read_is_open() || is_admin || is_reader => Ok(()),
            Scope::Admin if is_admin => Ok(()),
            Scope::Admin if is_reader => Err(Denied::Forbidden),
            Scope::Read | Scope::Admin => Err(Denied::Unauthorized),
        }
    }
}

/// Membership without an early exit on the first differing byte, so a token's
/// prefix cannot be found by timing.
fn contains(tokens: &[String], candidate: &str) -> bool {
    use subtle::ConstantTimeEq;
    tokens.iter().fold(false, |found, t| {
        found | bool::from(t.as_bytes().ct_eq(candidate.as_bytes()))
    })
}

/// The scope a route needs: health, readiness, the API description and the
/// dashboard's page, script and style sheet (which hold no data: the page asks
/// for a read token when the API needs one) are open; uploading hits is admin;
/// everything else reads.
#[must_use]
pub fn scope_of(method: &str, path: &str) -> Scope {
    match (method, path) {
        (_, "/healthz" | "/readyz" | "/api/v1/openapi.json") => Scope::Open,
        ("GET", "/" | "/dashboard/app.js" | "/dashboard/style.css") => Scope::Open,
        ("POST", "/api/v1/hits") => Scope::Admin,
        _ => Scope::Read,
    }
}

/// The token of an `Authorization: Bearer <token>` header value.
#[must_use]
pub fn bearer(header: &str) -> Option<&str> {
    let (scheme, token) = header.trim().split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then_some(token.trim())
        .filter(|t| !t.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    const READ: &str = "read-token-0123456789";
    const ADMIN: &str = "admin-token-0123456789";

    fn config() -> ApiConfig {
        ApiConfig::validate(&RawApi {
            read_tokens: vec![READ.into()],
            admin_tokens: vec![ADMIN.into()],
            cors_allowed_origins: vec!["https://vts.example.org".into()],
        })
        .expect("valid")
    }

    #[test]
    fn read_and_admin_scopes_are_separate() {
        let c = config();
        assert_eq!(c.check(Scope::Read, Some(READ)), Ok(()));
        assert_eq!(c.check(Scope::Read, Some(ADMIN)), Ok(()));
        assert_eq!(c.check(Scope::Admin, Some(ADMIN)), Ok(()));
        assert_eq!(c.check(Scope::Admin, Some(READ)), Err(Denied::Forbidden));
        assert_eq!(c.check(Scope::Read, None), Err(Denied::Unauthorized));
        assert_eq!(
            c.check(Scope::Read, Some("read-token-012345678")),
            Err(Denied::Unauthorized)
        );
        assert_eq!(c.check(Scope::Open, None), Ok(()));
    }

    #[test]
    fn without_read_tokens_reading_is_open_but_writing_is_not() {
        let c = ApiConfig::default();
        assert_eq!(c.check(Scope::Read, None), Ok(()));
        assert_eq!(c.check(Scope::Admin, None), Err(Denied::Unauthorized));
        assert_eq!(
            c.check(Scope::Admin, Some(ADMIN)),
            Err(Denied::Unauthorized)
        );
    }

    #[test]
    fn routes_map_to_scopes() {
        assert_eq!(scope_of("GET", "/healthz"), Scope::Open);
        assert_eq!(scope_of("GET", "/readyz"), Scope::Open);
        assert_eq!(scope_of("POST", "/api/v1/hits"), Scope::Admin);
        assert_eq!(scope_of("GET", "/api/v1/vessels"), Scope::Read);
        assert_eq!(scope_of("GET", "/api/v1/stream"), Scope::Read);
        assert_eq!(scope_of("GET", "/"), Scope::Open);
        assert_eq!(scope_of("GET", "/dashboard/app.js"), Scope::Open);
        assert_eq!(scope_of("GET", "/api/v1/overlay.json"), Scope::Read);
        assert_eq!(scope_of("GET", "/api/v1/coverage.png"), Scope::Read);
    }

    #[test]
    fn weak_tokens_and_bad_origins_are_refused() {
        let raw = RawApi {
            admin_tokens: vec!["short".into()],
            ..RawApi::default()
        };
        assert_eq!(
            ApiConfig::validate(&raw),
            Err(ApiConfigError::WeakToken {
                key: "admin_tokens"
            })
        );
        let raw = RawApi {
            cors_allowed_origins: vec!["https://x.org/path".into()],
            ..RawApi::default()
        };
        assert!(matches!(
            ApiConfig::validate(&raw),
            Err(ApiConfigError::BadOrigin(_))
        ));
    }

    #[test]
    fn bearer_tokens_are_read_from_the_header() {
        assert_eq!(bearer("Bearer abc"), Some("abc"));
        assert_eq!(bearer("bearer  abc "), Some("abc"));
        assert_eq!(bearer("Basic abc"), None);
        assert_eq!(bearer("Bearer "), None);
    }
}
