//! Bearer tokens, roles and browser sessions. Write routes (POST, DELETE)
//! need a `designer` token, read routes a `reader` or `designer` one. With
//! no tokens configured there is no auth, and the service binds to loopback
//! only.
//!
//! The tokens file has one token a line: `ROLE TOKEN [LABEL]`, `#` starts a
//! comment. Tokens are compared in constant time, and only their labels
//! are ever logged. The file is read again when it changes (looked at, at
//! most every [`RELOAD_EVERY`]): a token removed from it stops working, for
//! programs and for the browser sessions it opened, without a restart. A
//! file that no longer parses accepts no token at all until it is mended
//! (auth never turns off once on: the listen address was chosen by it).
//!
//! Browser sessions (the board's login): a token typed into `/login` opens
//! a server-side session (a random id in an `HttpOnly`, `SameSite=Strict`
//! cookie, `Secure` when the request came over TLS through a proxy that
//! says so) that ends at logout, after [`SESSION_TTL`], at a restart (they
//! live in memory) or when its token leaves the tokens file. Each session
//! has its own CSRF token, which the page's forms carry in a hidden field
//! and the server checks, on top of SameSite.
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant, SystemTime};

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Redirect, Response};
use sha2::{Digest, Sha256};
use uuid::Uuid;

use crate::service::domain::error::AppError;

/// What a token may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// Read routes.
    Reader,
    /// Read and write routes.
    Designer,
}

impl Role {
    fn parse(s: &str) -> Option<Role> {
        match s {
            "reader" => Some(Role::Reader),
            "designer" => Some(Role::Designer),
            _ => None,
        }
    }

    /// The role's name.
    pub fn name(self) -> &'static str {
        match self {
            Role::Reader => "reader",
            Role::Designer => "designer",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct Entry {
    role: Role,
    // SHA-256 of the token: equal-length digests compare in constant time
    // whatever the token lengths, and the secret itself is not kept.
    digest: [u8; 32],
    label: String,
}

/// The configured tokens.
#[derive(Debug, Clone, Default)]
pub struct Tokens {
    entries: Vec<Entry>,
}

/// Shortest token accepted in the file.
pub const MIN_TOKEN_LEN: usize = 16;

fn digest(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

fn ct_eq(a: &[u8; 32], b: &[u8; 32]) -> bool {
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl Tokens {
    /// No tokens: auth off.
    pub fn none() -> Tokens {
        Tokens::default()
    }

    /// Parse the tokens file text.
    pub fn parse(text: &str) -> Result<Tokens, String> {
        let mut entries = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let mut parts = line.split_whitespace();
            let (Some(role), Some(token)) = (parts.next(), parts.next()) else {
                return Err(format!("line {}: expected `ROLE TOKEN [LABEL]`", i + 1));
            };
            let role = Role::parse(role).ok_or_else(|| {
                format!(
                    "line {}: role must be `designer` or `reader` (got {role:?})",
                    i + 1
                )
            })?;
            if token.len() < MIN_TOKEN_LEN {
                return Err(format!(
                    "line {}: token is {} characters; at least {MIN_TOKEN_LEN} required",
                    i + 1,
                    token.len()
                ));
            }
            let label = parts.collect::<Vec<_>>().join(" ");
            let label = if label.is_empty() {
                format!("line {}", i + 1)
            } else {
                label
            };
            entries.push(Entry {
                role,
                digest: digest(token),
                label,
            });
        }
        if entries.is_empty() {
            return Err("the file holds no token".to_string());
        }
        Ok(Tokens { entries })
    }

    /// Read and parse a tokens file.
    pub fn from_file(path: &Path) -> Result<Tokens, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Tokens::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Auth is on.
    pub fn enabled(&self) -> bool {
        !self.entries.is_empty()
    }

    /// Number of tokens per role (designer, reader).
    pub fn counts(&self) -> (usize, usize) {
        let d = self
            .entries
            .iter()
            .filter(|e| e.role == Role::Designer)
            .count();
        (d, self.entries.len() - d)
    }

    /// The role and label of a presented token.
    pub fn lookup(&self, token: &str) -> Option<(Role, &str)> {
        self.lookup_digest(&digest(token))
    }

    fn lookup_digest(&self, d: &[u8; 32]) -> Option<(Role, &str)> {
        // Visit every entry so the time does not tell which one matched.
        let mut found = None;
        for e in &self.entries {
            if ct_eq(&e.digest, d) && found.is_none() {
                found = Some((e.role, e.label.as_str()));
            }
        }
        found
    }
}

/// Two secrets are equal, compared in constant time.
pub fn same_secret(a: &str, b: &str) -> bool {
    ct_eq(&digest(a), &digest(b))
}

/// Least time between two looks at the tokens file.
pub const RELOAD_EVERY: Duration = Duration::from_secs(2);

/// How long a browser session lasts after login (a launch-day shift).
pub const SESSION_TTL: Duration = Duration::from_secs(12 * 3600);

/// Most sessions one token keeps at once: a login beyond ends that
/// token's own oldest session, never another token's (so a reader logging
/// in over and over cannot log the designer out). Memory stays bounded by
/// the tokens file: at most this many sessions per token.
pub const MAX_SESSIONS_PER_TOKEN: usize = 32;

/// The session cookie's name.
pub const SESSION_COOKIE: &str = "chango_session";

/// Who is calling, as the handlers see it (a request extension).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The token's label (`local` with auth off).
    pub label: String,
    /// Its role.
    pub role: Role,
    /// The CSRF token a form of this caller must carry (`None` for a
    /// bearer token: no cookie, no cross-site risk).
    pub csrf: Option<String>,
    /// The session id, for a browser session.
    pub session: Option<String>,
}

#[derive(Debug, Clone)]
struct Session {
    digest: [u8; 32],
    csrf: String,
    expires: Instant,
}

/// Tokens (reloaded when their file changes) and browser sessions.
#[derive(Debug)]
pub struct Auth {
    enabled: bool,
    file: Option<PathBuf>,
    tokens: RwLock<Arc<Tokens>>,
    /// When the file was last looked at, and its modification time then.
    looked: Mutex<(Instant, Option<SystemTime>)>,
    sessions: Mutex<HashMap<String, Session>>,
    /// With auth off: the one CSRF token of the page's forms.
    open_csrf: String,
    /// Failed logins and bearer tokens per client address.
    pub throttle: super::throttle::Throttle,
}

fn random_hex() -> String {
    // Two v4 UUIDs: 244 random bits from the operating system's generator.
    format!("{}{}", Uuid::new_v4().simple(), Uuid::new_v4().simple())
}

fn modified(p: &Path) -> Option<SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

impl Auth {
    /// Auth over `tokens`, read from `file` (reloaded when it changes).
    pub fn new(tokens: Tokens, file: Option<PathBuf>) -> Auth {
        let mtime = file.as_deref().and_then(modified);
        Auth {
            enabled: tokens.enabled(),
            file,
            tokens: RwLock::new(Arc::new(tokens)),
            looked: Mutex::new((Instant::now(), mtime)),
            sessions: Mutex::new(HashMap::new()),
            open_csrf: random_hex(),
            throttle: super::throttle::Throttle::default(),
        }
    }

    /// No auth (tests of the router alone).
    pub fn none() -> Auth {
        Auth::new(Tokens::none(), None)
    }

    /// Auth is on.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The tokens in force, the file read again if it changed.
    pub fn tokens(&self) -> Arc<Tokens> {
        if let Some(file) = &self.file {
            let mut looked = self.looked.lock().unwrap_or_else(|e| e.into_inner());
            if looked.0.elapsed() >= RELOAD_EVERY {
                let now = modified(file);
                looked.0 = Instant::now();
                if now != looked.1 {
                    looked.1 = now;
                    let next = match Tokens::from_file(file) {
                        Ok(t) => {
                            let (designers, readers) = t.counts();
                            tracing::info!(designers, readers, "tokens file changed: reloaded");
                            t
                        }
                        Err(e) => {
                            tracing::error!(error = %e, "tokens file changed and does not parse: no token is accepted until it does");
                            Tokens::none()
                        }
                    };
                    *self.tokens.write().unwrap_or_else(|e| e.into_inner()) = Arc::new(next);
                }
            }
        }
        self.tokens
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The caller of a bearer token.
    pub fn bearer(&self, token: &str) -> Option<Caller> {
        let tokens = self.tokens();
        tokens.lookup(token).map(|(role, label)| Caller {
            label: label.to_string(),
            role,
            csrf: None,
            session: None,
        })
    }

    /// The caller with auth off.
    pub fn open_caller(&self) -> Caller {
        Caller {
            label: "local".to_string(),
            role: Role::Designer,
            csrf: Some(self.open_csrf.clone()),
            session: None,
        }
    }

    fn sessions(&self) -> std::sync::MutexGuard<'_, HashMap<String, Session>> {
        self.sessions.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Open a session for a known token: its id and caller.
    pub fn login(&self, token: &str) -> Option<(String, Caller)> {
        let mut caller = self.bearer(token)?;
        let id = random_hex();
        let csrf = random_hex();
        let now = Instant::now();
        let mine = digest(token);
        let mut map = self.sessions();
        map.retain(|_, s| s.expires > now);
        let own = map.values().filter(|s| ct_eq(&s.digest, &mine)).count();
        if own >= MAX_SESSIONS_PER_TOKEN {
            if let Some(oldest) = map
                .iter()
                .filter(|(_, s)| ct_eq(&s.digest, &mine))
                .min_by_key(|(_, s)| s.expires)
                .map(|(k, _)| k.clone())
            {
                map.remove(&oldest);
            }
        }
        map.insert(
            id.clone(),
            Session {
                digest: mine,
                csrf: csrf.clone(),
                expires: now + SESSION_TTL,
            },
        );
        caller.csrf = Some(csrf);
        caller.session = Some(id.clone());
        Some((id, caller))
    }

    /// The caller of a live session whose token is still in the file.
    pub fn session(&self, id: &str) -> Option<Caller> {
        let s = {
            let mut map = self.sessions();
            match map.get(id) {
                Some(s) if s.expires > Instant::now() => s.clone(),
                Some(_) => {
                    map.remove(id);
                    return None;
                }
                None => return None,
            }
        };
        let tokens = self.tokens();
        match tokens.lookup_digest(&s.digest) {
            Some((role, label)) => Some(Caller {
                label: label.to_string(),
                role,
                csrf: Some(s.csrf),
                session: Some(id.to_string()),
            }),
            None => {
                // Its token was removed: the session ends with it.
                self.sessions().remove(id);
                None
            }
        }
    }

    /// End a session.
    pub fn logout(&self, id: &str) {
        self.sessions().remove(id);
    }
}

/// The value of cookie `name` in a request's `Cookie` headers.
pub fn cookie(headers: &HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.trim().to_string())
}

/// The request came over TLS (through a proxy that says so): cookies
/// then carry `Secure`.
pub fn over_tls(headers: &HeaderMap) -> bool {
    let proto = headers
        .get("x-forwarded-proto")
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.trim().eq_ignore_ascii_case("https"));
    let forwarded = headers
        .get(header::FORWARDED)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.to_ascii_lowercase().contains("proto=https"));
    proto || forwarded
}

fn bearer_of(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| {
            v.strip_prefix("Bearer ")
                .or_else(|| v.strip_prefix("bearer "))
        })
        .map(str::trim)
}

fn too_weak(caller: &Caller, needed: Role) -> Option<Response> {
    (caller.role < needed).then(|| {
        tracing::info!(
            token = caller.label,
            role = caller.role.name(),
            "token refused for a write route"
        );
        AppError::new(
            StatusCode::FORBIDDEN,
            "forbidden",
            format!(
                "this route needs the `{}` role; the token has `{}`",
                needed.name(),
                caller.role.name()
            ),
        )
        .into_response()
    })
}

/// Middleware on the pages (`/`, `/launches/…`): a bearer token or a
/// browser session; a browser without either is sent to `/login`, a
/// program answered 401. POST needs a designer.
pub async fn require_page(State(auth): State<Arc<Auth>>, mut req: Request, next: Next) -> Response {
    let caller = if !auth.enabled() {
        Some(auth.open_caller())
    } else if let Some(token) = bearer_of(req.headers()) {
        match checked_bearer(&auth, token, peer_ip(req.extensions())) {
            Ok(c) => Some(c),
            Err(answer) => return answer,
        }
    } else {
        cookie(req.headers(), SESSION_COOKIE).and_then(|id| auth.session(&id))
    };
    let Some(caller) = caller else {
        let browser = req
            .headers()
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|a| a.contains("text/html"));
        if browser && req.method() == Method::GET {
            let next_path = req
                .uri()
                .path_and_query()
                .map(|p| p.as_str().to_string())
                .unwrap_or_else(|| "/".into());
            let q: String = form_urlencoded::Serializer::new(String::new())
                .append_pair("next", &next_path)
                .finish();
            return Redirect::to(&format!("/login?{q}")).into_response();
        }
        return AppError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "log in at /login, or give a bearer token (Authorization: Bearer TOKEN)",
        )
        .into_response();
    };
    if let Some(refused) = too_weak(&caller, required_role(req.method())) {
        return refused;
    }
    tracing::Span::current().record("token", caller.label.as_str());
    req.extensions_mut().insert(caller);
    next.run(req).await
}

/// The client's address (the TCP peer), when the server recorded it.
pub fn peer_ip(headers_of: &axum::http::Extensions) -> Option<std::net::IpAddr> {
    headers_of
        .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
        .map(|c| c.0.ip())
}

/// 429 + Retry-After for an address still blocked after failed tokens.
pub fn throttled(left: Duration) -> Response {
    let mut e = AppError::new(
        StatusCode::TOO_MANY_REQUESTS,
        "too_many_failures",
        "too many failed tokens from this address: wait for Retry-After seconds",
    );
    e.retry_after_s = Some(super::throttle::retry_after_s(left));
    e.into_response()
}

/// Look up a bearer token of a request from `peer`: `Err` with the answer
/// (429 while the address is blocked, 401 for an unknown token, counted
/// and logged with the address), else its caller.
fn checked_bearer(
    auth: &Auth,
    token: &str,
    peer: Option<std::net::IpAddr>,
) -> Result<Caller, Response> {
    if let Some(left) = peer.and_then(|ip| auth.throttle.blocked(ip)) {
        return Err(throttled(left));
    }
    match auth.bearer(token) {
        Some(c) => {
            if let Some(ip) = peer {
                auth.throttle.succeeded(ip);
            }
            Ok(c)
        }
        None => {
            let (failures, block) = peer.map_or((0, None), |ip| {
                auth.throttle.failed(ip, super::throttle::Kind::Bearer)
            });
            tracing::warn!(
                address = ?peer,
                failures,
                blocked_s = block.map(|b| b.as_secs_f64()),
                "unknown bearer token refused"
            );
            Err(AppError::new(
                StatusCode::UNAUTHORIZED,
                "unauthorized",
                "unknown bearer token",
            )
            .into_response())
        }
    }
}

/// The role a method needs.
pub fn required_role(method: &Method) -> Role {
    if method == Method::GET || method == Method::HEAD || method == Method::OPTIONS {
        Role::Reader
    } else {
        Role::Designer
    }
}

/// Middleware on the `/v1` routes: 401 without a known token, 403 when the
/// token's role is too weak. A browser session is taken for reads only. The caller goes to the handler as a
/// [`Caller`] extension.
pub async fn require_token(
    State(auth): State<Arc<Auth>>,
    mut req: Request,
    next: Next,
) -> Response {
    if !auth.enabled() {
        let mut c = auth.open_caller();
        c.csrf = None;
        req.extensions_mut().insert(c);
        return next.run(req).await;
    }
    let needed = required_role(req.method());
    let Some(token) = bearer_of(req.headers()) else {
        // A browser session may read (the board links to the selected
        // table's CSV); writes on /v1 always need a bearer token, so no
        // form elsewhere can make a logged-in browser write.
        if needed == Role::Reader {
            if let Some(caller) =
                cookie(req.headers(), SESSION_COOKIE).and_then(|id| auth.session(&id))
            {
                tracing::Span::current().record("token", caller.label.as_str());
                req.extensions_mut().insert(caller);
                return next.run(req).await;
            }
        }
        return AppError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "a bearer token is required (Authorization: Bearer TOKEN)",
        )
        .into_response();
    };
    match checked_bearer(&auth, token, peer_ip(req.extensions())) {
        Err(answer) => answer,
        Ok(caller) => {
            if let Some(refused) = too_weak(&caller, needed) {
                return refused;
            }
            tracing::Span::current().record("token", caller.label.as_str());
            req.extensions_mut().insert(caller);
            next.run(req).await
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_roles_and_refuses_short_tokens() {
        let t = Tokens::parse("# c\ndesigner aaaaaaaaaaaaaaaa console\nreader bbbbbbbbbbbbbbbb\n")
            .unwrap();
        assert_eq!(t.counts(), (1, 1));
        assert_eq!(
            t.lookup("aaaaaaaaaaaaaaaa").map(|x| x.0),
            Some(Role::Designer)
        );
        assert_eq!(t.lookup("bbbbbbbbbbbbbbbb").map(|x| x.1), Some("line 3"));
        assert!(t.lookup("cccccccccccccccc").is_none());
        assert!(Tokens::parse("designer short")
            .unwrap_err()
            .contains("at least 16"));
        assert!(Tokens::parse("admin aaaaaaaaaaaaaaaa")
            .unwrap_err()
            .contains("role"));
        assert!(Tokens::parse("# nothing\n").is_err());
    }

    /// A session lives while its token is in the file: removing the
    /// token ends it (and the bearer token) without a restart; logout
    /// ends it at once; each session has its own CSRF token.
    #[test]
    fn sessions_end_with_their_token_or_logout() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("tokens");
        let d = "dddddddddddddddd";
        let r = "rrrrrrrrrrrrrrrr";
        std::fs::write(&f, format!("designer {d} console\nreader {r} wall\n")).unwrap();
        let auth = Auth::new(Tokens::from_file(&f).unwrap(), Some(f.clone()));
        assert!(auth.login("nonenonenonenone").is_none());
        let (sd, cd) = auth.login(d).unwrap();
        let (sr, cr) = auth.login(r).unwrap();
        assert_eq!(auth.session(&sd).unwrap().role, Role::Designer);
        assert_eq!(auth.session(&sr).unwrap().label, "wall");
        assert_ne!(cd.csrf, cr.csrf);
        assert_ne!(sd, sr);
        auth.logout(&sd);
        assert!(auth.session(&sd).is_none());
        // Remove the reader's token; a different size and mtime.
        std::thread::sleep(Duration::from_millis(20));
        std::fs::write(&f, format!("designer {d} console\n")).unwrap();
        std::thread::sleep(RELOAD_EVERY + Duration::from_millis(100));
        assert!(auth.session(&sr).is_none(), "its token is gone");
        assert!(auth.bearer(r).is_none());
        assert!(auth.bearer(d).is_some());
        // A file that no longer parses accepts nothing, and auth stays on.
        std::fs::write(&f, "garbage\n").unwrap();
        std::thread::sleep(RELOAD_EVERY + Duration::from_millis(100));
        assert!(auth.bearer(d).is_none());
        assert!(auth.enabled());
    }

    /// Issue 25 #4: 4 200 logins of a reader (more than the old global
    /// cap of 4 096) end only the reader's own oldest sessions; the
    /// designer's session lives on.
    #[test]
    fn a_readers_logins_never_end_another_tokens_session() {
        let d = "dddddddddddddddd";
        let r = "rrrrrrrrrrrrrrrr";
        let auth = Auth::new(
            Tokens::parse(&format!("designer {d} console\nreader {r} wall\n")).unwrap(),
            None,
        );
        let (designer, _) = auth.login(d).unwrap();
        let (first_reader, _) = auth.login(r).unwrap();
        let mut last = String::new();
        for _ in 0..4200 {
            last = auth.login(r).unwrap().0;
        }
        assert_eq!(
            auth.session(&designer).map(|c| c.role),
            Some(Role::Designer),
            "the designer was logged out by a reader's logins"
        );
        assert!(auth.session(&last).is_some(), "the newest session lives");
        assert!(
            auth.session(&first_reader).is_none(),
            "the reader's oldest session went"
        );
        assert!(auth.sessions().len() <= 2 * MAX_SESSIONS_PER_TOKEN);
    }

    #[test]
    fn cookies_and_tls_are_read_from_headers() {
        let mut h = HeaderMap::new();
        h.insert(
            header::COOKIE,
            "a=1; chango_session=abc ; b=2".parse().unwrap(),
        );
        assert_eq!(cookie(&h, SESSION_COOKIE).as_deref(), Some("abc"));
        assert_eq!(cookie(&h, "c"), None);
        assert!(!over_tls(&h));
        h.insert("x-forwarded-proto", "https".parse().unwrap());
        assert!(over_tls(&h));
    }

    #[test]
    fn write_methods_need_designer() {
        assert_eq!(required_role(&Method::GET), Role::Reader);
        assert_eq!(required_role(&Method::POST), Role::Designer);
        assert_eq!(required_role(&Method::DELETE), Role::Designer);
    }
}
