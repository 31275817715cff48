//! The launch-day board's routes at `/launches/{launch}`, and the browser
//! login's. The board's data is gathered in `board_data`; its view is
//! `http::pages::board` (maud, escaped by default).
//!
//! Server-rendered HTML with no external assets, in type large enough to
//! read across a control room: the verdict of the selected table on the
//! newest balloon, the selected table and its SHA-256 with the selection
//! log, a timeline of the balloons with each one's verdict on the selected
//! table and on its own design, the selected table's q·alpha_t peak per
//! balloon against the limit (inline SVG), the wind change from the
//! balloon the selected table was designed on to the newest (the winds
//! plot of `src/plot`), and the jobs in flight. The part that changes is
//! polled every few seconds (`pages::board::POLL_S`) from `…/live` and swapped in place.
//!
//! Designers see a form that selects a table (CSRF token in a hidden field,
//! checked, on top of the `SameSite=Strict` session cookie and an `Origin`
//! check); readers see the board only.

use std::collections::HashMap;

use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use axum::Extension;
use bytes::Bytes;
use maud::Markup;

use super::board_data::{board_data, BoardData};
use super::selecting::append_selection;
use super::AppState;
use crate::engine::models::case::{Case, EnvironmentCase};
use crate::plot::{self, WindProfile, WindSource};
use crate::service::domain::error::{ApiPath, AppError};
use crate::service::domain::ids::check_id;
use crate::service::http::auth::{cookie, over_tls, Auth, Caller, SESSION_COOKIE, SESSION_TTL};
use crate::service::http::pages::board::{self as view, JobLine, LiveExtras};
use crate::service::http::pages::{self, html_response};
use crate::service::store::{JobState, VersionSelector};
use crate::service::work::cpu::run_cpu;

/// The winds of the balloon the selected table was designed on and of the
/// newest balloon (`None` when there is no selected table or no balloon).
async fn winds_figure(st: &AppState, d: &BoardData) -> Result<Option<String>, AppError> {
    let (Some(sel), Some(newest)) = (&d.selected, d.rows.last()) else {
        return Ok(None);
    };
    let Some(v) = st
        .store
        .get_version(&d.launch, VersionSelector::Number(sel.version))
        .await?
    else {
        return Ok(None);
    };
    // The stored environment and case are JSON of up to megabytes (a dense
    // profile): parsed on the pool with the plot, not on the runtime.
    let environment = v.environment.clone();
    let newest_case_json = newest.job.case_json.clone();
    let title = if newest.job.id == v.head.job_id {
        format!(
            "Winds: {} the newest balloon {} is the selected table v{}'s own",
            d.launch, newest.job.balloon_id, v.head.version
        )
    } else {
        format!(
            "Wind change: {} newest balloon {} vs {} (v{}'s design balloon)",
            d.launch, newest.job.balloon_id, v.head.balloon_id, v.head.version
        )
    };
    let labels = (
        format!(
            "{} — the selected table v{} was designed on it",
            v.head.balloon_id, v.head.version
        ),
        format!("{} — the newest balloon", newest.job.balloon_id),
    );
    let same = newest.job.id == v.head.job_id;
    let svg = run_cpu(&st.cpu, move || {
        let env: EnvironmentCase =
            serde_json::from_str(&environment).map_err(AppError::internal)?;
        let newest_case: Option<Case> = serde_json::from_str(&newest_case_json).ok();
        let mut profiles = vec![WindProfile::prepared(&labels.0, &env.wind)];
        if let Some(c) = newest_case.filter(|_| !same) {
            let mut p = WindProfile::prepared(&labels.1, &c.environment.wind);
            // Its own style: drawn as a solid line over the wide band.
            p.source = WindSource::Measured;
            profiles.push(p);
        }
        Ok::<_, AppError>(plot::winds_svg(&title, &profiles, 40_000.0))
    })
    .await??;
    Ok(Some(svg))
}

/// What the live part shows besides the board's data: the jobs' progress,
/// the wind figure, the time and the balloon-age setting.
async fn live_extras(st: &AppState, d: &BoardData) -> Result<LiveExtras, AppError> {
    let winds = match winds_figure(st, d).await {
        Ok(Some(svg)) => Some(Ok(svg)),
        Ok(None) => None,
        Err(e) => Some(Err(e.to_string())),
    };
    let jobs = d
        .rows
        .iter()
        .filter(|r| matches!(r.job.state, JobState::Queued | JobState::Running))
        .map(|r| {
            let p = st.pool.live().progress(r.job.id).or(r.job.progress);
            JobLine {
                balloon_id: r.job.balloon_id.clone(),
                state: r.job.state.as_str().to_string(),
                progress: p
                    .map(|p| format!("Powell iteration {}, cost {:.3e}", p.iteration, p.cost))
                    .unwrap_or_else(|| "—".into()),
                created_at: r.job.created_at.clone(),
            }
        })
        .collect();
    Ok(LiveExtras {
        jobs,
        winds,
        now: crate::service::base::time::now_rfc3339(),
        max_balloon_age_s: st.settings.board_max_balloon_age_min * 60.0,
    })
}

/// `GET /launches/{launch}`: the board.
pub async fn board(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    ApiPath(launch): ApiPath<String>,
) -> Result<Response, AppError> {
    let d = board_data(&st, &launch).await?;
    let x = live_extras(&st, &d).await?;
    Ok(html_response(StatusCode::OK, view::page(&d, &caller, &x)))
}

/// `GET /static/board.js`: the board's script (same origin, so that the
/// pages need no inline script).
pub async fn board_js() -> Response {
    let mut r = (StatusCode::OK, view::BOARD_JS).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/javascript; charset=utf-8"),
    );
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    r
}

/// The entity tag of a live part: the first 16 bytes of its SHA-256.
pub fn live_etag(body: &str) -> String {
    use sha2::{Digest, Sha256};
    let d = Sha256::digest(body.as_bytes());
    let hex: String = d[..16].iter().map(|b| format!("{b:02x}")).collect();
    format!("\"{hex}\"")
}

/// Whether an `If-None-Match` header names `etag` (or is `*`).
fn etag_matches(headers: &HeaderMap, etag: &str) -> bool {
    headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(|t| t.trim().trim_start_matches("W/"))
        .any(|t| t == etag || t == "*")
}

/// `GET /launches/{launch}/live`: the board's live part (HTML fragment),
/// with an `ETag`; a poll whose `If-None-Match` names the part as it is
/// answers 304 with no body (the board polls every few seconds, and the
/// part with a dense version's wind figure is over a megabyte).
pub async fn live(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let d = board_data(&st, &launch).await?;
    let x = live_extras(&st, &d).await?;
    let mut body = view::live(&d, &x).into_string();
    body.push('\n');
    let etag = live_etag(&body);
    let mut r = if etag_matches(&headers, &etag) {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        html_response(StatusCode::OK, maud::PreEscaped(body))
    };
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    if let Ok(v) = HeaderValue::from_str(&etag) {
        r.headers_mut().insert(header::ETAG, v);
    }
    Ok(r)
}

fn form_fields(body: &Bytes) -> HashMap<String, String> {
    form_urlencoded::parse(body).into_owned().collect()
}

/// A form post comes from this service's own pages: its `Origin` (when the
/// browser sends one) is this host.
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok()) else {
        return true;
    };
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let bare = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .unwrap_or("");
    !host.is_empty() && bare == host
}

fn refused_page(
    status: StatusCode,
    caller: Option<&Caller>,
    message: &str,
    back: &str,
) -> Response {
    html_response(status, pages::refused(caller, message, back))
}

/// `POST /launches/{launch}/selection` (a form of the board; designer).
pub async fn select_form(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    ApiPath(launch): ApiPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    let back = format!("/launches/{launch}");
    let f = form_fields(&body);
    let csrf_ok = match &caller.csrf {
        // A cookie session (or auth off): the form must carry its token.
        Some(want) => f
            .get("csrf")
            .is_some_and(|got| crate::service::http::auth::same_secret(got, want)),
        // A bearer token is not sent by a browser on its own.
        None => true,
    };
    if !csrf_ok || !same_origin(&headers) {
        tracing::warn!(token = %caller.label, "selection form refused: CSRF token or origin does not match");
        return Ok(refused_page(
            StatusCode::FORBIDDEN,
            Some(&caller),
            "this form was not sent from this service's board (CSRF check failed): reload the board and try again",
            &back,
        ));
    }
    let version = match f.get("version").map(|v| v.trim().parse::<i64>()) {
        Some(Ok(v)) => v,
        _ => {
            return Ok(refused_page(
                StatusCode::UNPROCESSABLE_ENTITY,
                Some(&caller),
                "version: must be a whole number from 1",
                &back,
            ))
        }
    };
    let note = f.get("note").map(String::as_str).unwrap_or("");
    let confirm = f
        .get("confirm")
        .map(String::as_str)
        .filter(|c| !c.is_empty());
    match append_selection(&st, &launch, &caller, version, note, confirm).await {
        Ok(_) => Ok(Redirect::to(&back).into_response()),
        // The guard: a table not GO on the newest balloon needs the
        // confirmation step, which names what failed and asks for a note.
        Err(e) if e.code == "selection_not_go" => Ok(html_response(
            StatusCode::CONFLICT,
            view::confirm_page(
                &caller,
                &launch,
                version,
                &e.message,
                e.failed.as_deref().unwrap_or(&[]),
                note,
            ),
        )),
        Err(e) if e.status.is_client_error() => {
            Ok(refused_page(e.status, Some(&caller), &e.message, &back))
        }
        Err(e) => Err(e),
    }
}

/// A `next` that stays on this site: a same-origin path
/// ([`crate::service::http::redirect::same_origin_path`]), else `/`.
fn safe_next(next: Option<&String>) -> String {
    next.and_then(|n| crate::service::http::redirect::same_origin_path(n))
        .unwrap_or_else(|| "/".to_string())
}

fn login_page(auth: &Auth, next: &str, message: Option<&str>) -> Markup {
    pages::login::login(auth.enabled(), next, message, SESSION_TTL.as_secs() / 3600)
}

/// `GET /login`.
pub async fn login_form(
    State(st): State<AppState>,
    axum::extract::RawQuery(q): axum::extract::RawQuery,
) -> Response {
    let fields: HashMap<String, String> = q
        .map(|q| form_urlencoded::parse(q.as_bytes()).into_owned().collect())
        .unwrap_or_default();
    let next = safe_next(fields.get("next"));
    html_response(StatusCode::OK, login_page(&st.auth, &next, None))
}

fn session_cookie(value: &str, max_age_s: u64, tls: bool) -> HeaderValue {
    let v = format!(
        "{SESSION_COOKIE}={value}; Path=/; Max-Age={max_age_s}; HttpOnly; SameSite=Strict{}",
        if tls { "; Secure" } else { "" }
    );
    HeaderValue::from_str(&v).unwrap_or_else(|_| HeaderValue::from_static("invalid=1"))
}

/// `POST /login` (form: `token`, `next`).
pub async fn login(
    State(st): State<AppState>,
    peer: Option<Extension<axum::extract::ConnectInfo<std::net::SocketAddr>>>,
    headers: HeaderMap,
    body: Bytes,
) -> Response {
    let peer = peer.map(|p| p.0 .0.ip());
    let f = form_fields(&body);
    let next = safe_next(f.get("next"));
    if !st.auth.enabled() {
        return crate::service::http::redirect::see_other(&next);
    }
    if !same_origin(&headers) {
        return refused_page(
            StatusCode::FORBIDDEN,
            None,
            "log in from this service's own login page",
            "/login",
        );
    }
    if let Some(left) = peer.and_then(|ip| st.auth.throttle.blocked(ip)) {
        tracing::warn!(address = ?peer, "browser login refused: too many failed tokens from this address");
        return crate::service::http::auth::throttled(left);
    }
    let token = f.get("token").map(|t| t.trim()).unwrap_or("");
    let opened = match st.auth.login(token).await {
        Ok(o) => o,
        Err(e) => return e.into_response(),
    };
    match opened {
        Some((id, caller)) => {
            if let Some(ip) = peer {
                st.auth.throttle.succeeded(ip);
            }
            tracing::info!(token = %caller.label, role = caller.role.name(), "browser session opened");
            let mut r = crate::service::http::redirect::see_other(&next);
            r.headers_mut().insert(
                header::SET_COOKIE,
                session_cookie(&id, SESSION_TTL.as_secs(), over_tls(&headers)),
            );
            r
        }
        None => {
            let (failures, block) = peer.map_or((0, None), |ip| {
                st.auth
                    .throttle
                    .failed(ip, crate::service::http::throttle::Kind::Login)
            });
            tracing::warn!(
                address = ?peer,
                failures,
                blocked_s = block.map(|b| b.as_secs_f64()),
                "browser login refused: unknown token"
            );
            html_response(
                StatusCode::UNAUTHORIZED,
                login_page(&st.auth, &next, Some("unknown token")),
            )
        }
    }
}

/// `POST /logout` (form: `csrf`): ends the session.
pub async fn logout(State(st): State<AppState>, headers: HeaderMap, body: Bytes) -> Response {
    let f = form_fields(&body);
    if let Some(id) = cookie(&headers, SESSION_COOKIE) {
        let found = match st.auth.session(&id).await {
            Ok(c) => c,
            Err(e) => return e.into_response(),
        };
        match found {
            Some(c)
                if f.get("csrf").is_some_and(|got| {
                    c.csrf
                        .as_deref()
                        .is_some_and(|w| crate::service::http::auth::same_secret(got, w))
                }) =>
            {
                if let Err(e) = st.auth.logout(&id).await {
                    return e.into_response();
                }
                tracing::info!(token = %c.label, "browser session closed");
            }
            Some(c) => {
                return refused_page(
                    StatusCode::FORBIDDEN,
                    Some(&c),
                    "logout refused: CSRF check failed",
                    "/",
                )
            }
            None => {}
        }
    }
    let mut r = Redirect::to("/login").into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        session_cookie("", 0, over_tls(&headers)),
    );
    r
}

/// `GET /kiosk?token=…&next=…`: a wall display's link. A `reader` token
/// opens a browser session (as `/login` does) and the answer is a redirect
/// to `next` (default `/`) that sets the session cookie, so that the token
/// is in the address bar only for that one request and the board's own
/// address carries none. Only reader tokens: a wall screen must never be
/// able to write, and a designer token in a bookmark or a browser history
/// on a shared screen would be a write credential left on it; a designer
/// token is refused (403) and opens nothing. The token is never logged
/// (the request's trace records only the path, not the query; see
/// `api::router`), and failures count toward the address's throttle.
pub async fn kiosk(
    State(st): State<AppState>,
    peer: Option<Extension<axum::extract::ConnectInfo<std::net::SocketAddr>>>,
    headers: HeaderMap,
    axum::extract::RawQuery(q): axum::extract::RawQuery,
) -> Response {
    let peer = peer.map(|p| p.0 .0.ip());
    let fields: HashMap<String, String> = q
        .map(|q| form_urlencoded::parse(q.as_bytes()).into_owned().collect())
        .unwrap_or_default();
    let next = safe_next(fields.get("next"));
    if !st.auth.enabled() {
        return crate::service::http::redirect::see_other(&next);
    }
    if let Some(left) = peer.and_then(|ip| st.auth.throttle.blocked(ip)) {
        tracing::warn!(address = ?peer, "kiosk link refused: too many failed tokens from this address");
        return crate::service::http::auth::throttled(left);
    }
    let token = fields.get("token").map(|t| t.trim()).unwrap_or("");
    match st.auth.bearer(token) {
        Some(c) if c.role == crate::service::http::auth::Role::Reader => {}
        Some(c) => {
            tracing::warn!(token = %c.label, "kiosk link refused: a designer token (kiosk links are for reader tokens)");
            return refused_page(
                StatusCode::FORBIDDEN,
                None,
                "a wall display's link takes a reader token only (it must never be able to write); log in at /login with a designer token instead",
                "/login",
            );
        }
        None => {
            let (failures, block) = peer.map_or((0, None), |ip| {
                st.auth
                    .throttle
                    .failed(ip, crate::service::http::throttle::Kind::Login)
            });
            tracing::warn!(
                address = ?peer,
                failures,
                blocked_s = block.map(|b| b.as_secs_f64()),
                "kiosk link refused: unknown token"
            );
            return refused_page(
                StatusCode::UNAUTHORIZED,
                None,
                "unknown token in the wall display's link",
                "/login",
            );
        }
    }
    let opened = match st.auth.login(token).await {
        Ok(o) => o,
        Err(e) => return e.into_response(),
    };
    let Some((id, caller)) = opened else {
        return refused_page(StatusCode::UNAUTHORIZED, None, "unknown token", "/login");
    };
    if let Some(ip) = peer {
        st.auth.throttle.succeeded(ip);
    }
    tracing::info!(token = %caller.label, role = caller.role.name(), "kiosk session opened");
    let mut r = crate::service::http::redirect::see_other(&next);
    r.headers_mut().insert(
        header::SET_COOKIE,
        session_cookie(&id, SESSION_TTL.as_secs(), over_tls(&headers)),
    );
    // The link itself carries a token: not to be kept or passed on.
    r.headers_mut().insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    r
}
