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
//! Browser sessions (the board's login): a token typed into `/login` (or a
//! reader's wall-display link, `/kiosk`) opens a server-side session (a
//! random id in an `HttpOnly`, `SameSite=Strict` cookie, `Secure` when the
//! request came over TLS through a proxy that says so) that ends at
//! logout, after [`SESSION_TTL`], or when its token leaves the tokens file,
//! and survives a restart: the service keeps its sessions in the store
//! (table `sessions`), as the SHA-256 of the cookie value and of the token
//! only, so that a copy of the table opens no session. Each session has its
//! own CSRF token (derived from the cookie value, so it is not stored),
//! which the page's forms carry in a hidden field and the server checks, on
//! top of SameSite. Without a store (unit tests) sessions live in memory.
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

use crate::service::base::time::{format_utc, now_rfc3339};
use crate::service::domain::error::AppError;
use crate::service::store::{NewSession, SessionRecord, Store};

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

fn hex(d: &[u8; 32]) -> String {
    d.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<[u8; 32]> {
    let mut out = [0u8; 32];
    if s.len() != 64 {
        return None;
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(s.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

/// The CSRF token of the session whose cookie value is `id`: derived, so
/// that the store need not keep it (its SHA-256 of the id gives nothing of it).
fn csrf_of(id: &str) -> String {
    hex(&digest(&format!("chango csrf\n{id}")))
}

/// Where the sessions are kept.
enum Sessions {
    /// In this process (no store: unit tests of the router alone).
    Memory(Mutex<HashMap<String, SessionRecord>>),
    /// In the store: they survive a restart.
    Store(Arc<dyn Store>),
}

impl std::fmt::Debug for Sessions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Sessions::Memory(_) => "Sessions::Memory",
            Sessions::Store(_) => "Sessions::Store",
        })
    }
}

/// A store failure while reading or writing a session: 503 + Retry-After
/// (the JSON error), never a 500: the caller may try again.
fn session_store_error(e: anyhow::Error) -> AppError {
    let out = AppError::from(e);
    if out.status == StatusCode::SERVICE_UNAVAILABLE {
        return out;
    }
    tracing::error!(error = ?out.source, "browser session store failed");
    let mut u = AppError::unavailable(
        "store_unavailable",
        "the store cannot read or write browser sessions now; retry later",
        crate::service::domain::error::STORE_RETRY_AFTER_S,
    );
    u.source = out.source;
    u
}

/// Tokens (reloaded when their file changes) and browser sessions.
#[derive(Debug)]
pub struct Auth {
    enabled: bool,
    file: Option<PathBuf>,
    tokens: RwLock<Arc<Tokens>>,
    /// When the file was last looked at, and its modification time then.
    looked: Mutex<(Instant, Option<SystemTime>)>,
    sessions: Sessions,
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
    /// Auth over `tokens`, read from `file` (reloaded when it changes),
    /// browser sessions in memory.
    pub fn new(tokens: Tokens, file: Option<PathBuf>) -> Auth {
        Auth::with_sessions(tokens, file, Sessions::Memory(Mutex::new(HashMap::new())))
    }

    /// Auth over `tokens` with the browser sessions kept in `store`.
    pub fn with_store(tokens: Tokens, file: Option<PathBuf>, store: Arc<dyn Store>) -> Auth {
        Auth::with_sessions(tokens, file, Sessions::Store(store))
    }

    fn with_sessions(tokens: Tokens, file: Option<PathBuf>, sessions: Sessions) -> Auth {
        let mtime = file.as_deref().and_then(modified);
        Auth {
            enabled: tokens.enabled(),
            file,
            tokens: RwLock::new(Arc::new(tokens)),
            looked: Mutex::new((Instant::now(), mtime)),
            sessions,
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

    fn memory(&self) -> Option<std::sync::MutexGuard<'_, HashMap<String, SessionRecord>>> {
        match &self.sessions {
            Sessions::Memory(m) => Some(m.lock().unwrap_or_else(|e| e.into_inner())),
            Sessions::Store(_) => None,
        }
    }

    /// Open a session for a known token: its id (the cookie value) and
    /// caller; `Ok(None)` for an unknown token. At most
    /// [`MAX_SESSIONS_PER_TOKEN`] per token: the token's own oldest goes.
    pub async fn login(&self, token: &str) -> Result<Option<(String, Caller)>, AppError> {
        let Some(mut caller) = self.bearer(token) else {
            return Ok(None);
        };
        let id = random_hex();
        let now = time::OffsetDateTime::now_utc();
        let s = NewSession {
            id_sha256: hex(&digest(&id)),
            token_sha256: hex(&digest(token)),
            created_at: format_utc(now),
            expires_at: format_utc(now + SESSION_TTL),
        };
        match &self.sessions {
            Sessions::Store(store) => {
                store
                    .create_session(s, MAX_SESSIONS_PER_TOKEN)
                    .await
                    .map_err(session_store_error)?;
            }
            Sessions::Memory(_) => {
                let mut map = self.memory().expect("memory sessions");
                map.retain(|_, x| x.expires_at > s.created_at);
                let mut own: Vec<(String, String)> = map
                    .iter()
                    .filter(|(_, x)| x.token_sha256 == s.token_sha256)
                    .map(|(k, x)| (x.created_at.clone(), k.clone()))
                    .collect();
                own.sort();
                let over = (own.len() + 1).saturating_sub(MAX_SESSIONS_PER_TOKEN);
                for (_, k) in own.into_iter().take(over) {
                    map.remove(&k);
                }
                map.insert(s.id_sha256.clone(), s);
            }
        }
        caller.csrf = Some(csrf_of(&id));
        caller.session = Some(id.clone());
        Ok(Some((id, caller)))
    }

    /// The caller of a live session whose token is still in the file;
    /// `Ok(None)` for no such session (unknown, expired, ended, or its
    /// token removed: then it is deleted); a store failure is a 503.
    pub async fn session(&self, id: &str) -> Result<Option<Caller>, AppError> {
        let key = hex(&digest(id));
        let now = now_rfc3339();
        let found = match &self.sessions {
            Sessions::Store(store) => store
                .get_session(&key, &now)
                .await
                .map_err(session_store_error)?,
            Sessions::Memory(_) => {
                let mut map = self.memory().expect("memory sessions");
                match map.get(&key) {
                    Some(s) if s.expires_at > now => Some(s.clone()),
                    Some(_) => {
                        map.remove(&key);
                        None
                    }
                    None => None,
                }
            }
        };
        let Some(s) = found else {
            return Ok(None);
        };
        let tokens = self.tokens();
        match unhex(&s.token_sha256).and_then(|d| tokens.lookup_digest(&d)) {
            Some((role, label)) => Ok(Some(Caller {
                label: label.to_string(),
                role,
                csrf: Some(csrf_of(id)),
                session: Some(id.to_string()),
            })),
            None => {
                // Its token was removed: the session ends with it.
                self.logout(id).await?;
                Ok(None)
            }
        }
    }

    /// End a session.
    pub async fn logout(&self, id: &str) -> Result<(), AppError> {
        let key = hex(&digest(id));
        match &self.sessions {
            Sessions::Store(store) => {
                store
                    .delete_session(&key)
                    .await
                    .map_err(session_store_error)?;
            }
            Sessions::Memory(_) => {
                self.memory().expect("memory sessions").remove(&key);
            }
        }
        Ok(())
    }

    /// How many live sessions the token has (tests and the cap).
    pub async fn sessions_of(&self, token: &str) -> Result<usize, AppError> {
        let t = hex(&digest(token));
        let now = now_rfc3339();
        Ok(match &self.sessions {
            Sessions::Store(store) => store
                .list_sessions(&t, &now)
                .await
                .map_err(session_store_error)?
                .len(),
            Sessions::Memory(_) => self
                .memory()
                .expect("memory sessions")
                .values()
                .filter(|s| s.token_sha256 == t && s.expires_at > now)
                .count(),
        })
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
    } else if let Some(id) = cookie(req.headers(), SESSION_COOKIE) {
        match auth.session(&id).await {
            Ok(c) => c,
            Err(e) => return e.into_response(),
        }
    } else {
        None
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
            let found = match cookie(req.headers(), SESSION_COOKIE) {
                Some(id) => match auth.session(&id).await {
                    Ok(c) => c,
                    Err(e) => return e.into_response(),
                },
                None => None,
            };
            if let Some(caller) = found {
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

    fn rt() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap()
    }

    /// A session lives while its token is in the file: removing the
    /// token ends it (and the bearer token) without a restart; logout
    /// ends it at once; each session has its own CSRF token.
    #[test]
    fn sessions_end_with_their_token_or_logout() {
        rt().block_on(async {
            let dir = tempfile::tempdir().unwrap();
            let f = dir.path().join("tokens");
            let d = "dddddddddddddddd";
            let r = "rrrrrrrrrrrrrrrr";
            std::fs::write(&f, format!("designer {d} console\nreader {r} wall\n")).unwrap();
            let auth = Auth::new(Tokens::from_file(&f).unwrap(), Some(f.clone()));
            assert!(auth.login("nonenonenonenone").await.unwrap().is_none());
            let (sd, cd) = auth.login(d).await.unwrap().unwrap();
            let (sr, cr) = auth.login(r).await.unwrap().unwrap();
            let s = |id: &str| {
                let id = id.to_string();
                let auth = &auth;
                async move { auth.session(&id).await.unwrap() }
            };
            assert_eq!(s(&sd).await.unwrap().role, Role::Designer);
            assert_eq!(s(&sr).await.unwrap().label, "wall");
            assert_eq!(
                s(&sd).await.unwrap().csrf,
                cd.csrf,
                "the CSRF token is the session's"
            );
            assert_ne!(cd.csrf, cr.csrf);
            assert_ne!(sd, sr);
            auth.logout(&sd).await.unwrap();
            assert!(s(&sd).await.is_none());
            // Remove the reader's token; a different size and mtime.
            std::thread::sleep(Duration::from_millis(20));
            std::fs::write(&f, format!("designer {d} console\n")).unwrap();
            std::thread::sleep(RELOAD_EVERY + Duration::from_millis(100));
            assert!(s(&sr).await.is_none(), "its token is gone");
            assert!(auth.bearer(r).is_none());
            assert!(auth.bearer(d).is_some());
            // A file that no longer parses accepts nothing, and auth stays on.
            std::fs::write(&f, "garbage\n").unwrap();
            std::thread::sleep(RELOAD_EVERY + Duration::from_millis(100));
            assert!(auth.bearer(d).is_none());
            assert!(auth.enabled());
        });
    }

    /// Issue 25 #4: 4 200 logins of a reader (more than the old global
    /// cap of 4 096) end only the reader's own oldest sessions; the
    /// designer's session lives on.
    #[test]
    fn a_readers_logins_never_end_another_tokens_session() {
        rt().block_on(async {
            let d = "dddddddddddddddd";
            let r = "rrrrrrrrrrrrrrrr";
            let auth = Auth::new(
                Tokens::parse(&format!("designer {d} console\nreader {r} wall\n")).unwrap(),
                None,
            );
            let (designer, _) = auth.login(d).await.unwrap().unwrap();
            let (first_reader, _) = auth.login(r).await.unwrap().unwrap();
            let mut last = String::new();
            for _ in 0..4200 {
                last = auth.login(r).await.unwrap().unwrap().0;
            }
            assert_eq!(
                auth.session(&designer).await.unwrap().map(|c| c.role),
                Some(Role::Designer),
                "the designer was logged out by a reader's logins"
            );
            assert!(
                auth.session(&last).await.unwrap().is_some(),
                "the newest session lives"
            );
            assert!(
                auth.session(&first_reader).await.unwrap().is_none(),
                "the reader's oldest session went"
            );
            assert_eq!(auth.sessions_of(r).await.unwrap(), MAX_SESSIONS_PER_TOKEN);
            assert_eq!(auth.sessions_of(d).await.unwrap(), 1);
        });
    }

    /// Only digests are kept: the cookie value and the token never appear
    /// in what is stored, and the CSRF token is not the digest's.
    #[test]
    fn sessions_keep_only_digests() {
        rt().block_on(async {
            let d = "dddddddddddddddd";
            let auth = Auth::new(
                Tokens::parse(&format!("designer {d} console\n")).unwrap(),
                None,
            );
            let (id, c) = auth.login(d).await.unwrap().unwrap();
            let map = auth.memory().unwrap();
            let kept = format!("{:?}", map.values().collect::<Vec<_>>());
            let keys = format!("{:?}", map.keys().collect::<Vec<_>>());
            assert!(!kept.contains(&id) && !keys.contains(&id), "{kept}");
            assert!(!kept.contains(d), "{kept}");
            assert!(keys.contains(&hex(&digest(&id))), "{keys}");
            assert!(!kept.contains(c.csrf.as_deref().unwrap()), "{kept}");
        });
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
