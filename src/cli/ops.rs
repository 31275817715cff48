//! `chango backup` and `chango verify`: the operations kit (README,
//! "Operations"; deploy/README.md). Both find the database as `chango
//! serve` does (`--database-url`, else the settings file and
//! `CHANGO_DATABASE_URL`, else `./chango.db`).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use crate::service::config::Settings;
use crate::service::store::audit::{self, sha256_hex};
use crate::service::store::postgres::redacted;
use crate::service::store::{normalize_url, Backend};

/// Where the database is, as `chango serve` finds it.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct StoreArgs {
    /// Settings file (.toml or .json) naming the database; also `CHANGO_CONFIG`.
    #[arg(long, env = "CHANGO_CONFIG")]
    pub config: Option<PathBuf>,
    /// Database URL (an SQLite file path or `sqlite://…`, or `postgres://…`),
    /// overriding the file and `CHANGO_DATABASE_URL`.
    #[arg(long)]
    pub database_url: Option<String>,
}

impl StoreArgs {
    fn settings(&self) -> Result<Settings> {
        let mut s = Settings::load(self.config.as_deref(), |k| std::env::var(k).ok())?;
        if let Some(u) = &self.database_url {
            s.database_url = u.clone();
        }
        Ok(s)
    }
}

/// Flags of `chango backup`.
#[derive(Debug, Clone, clap::Args)]
pub struct BackupArgs {
    /// The backup file to write. It is written beside PATH under a
    /// temporary name, checked, synced, then renamed to PATH, so PATH is
    /// never a partial backup (an existing PATH is replaced whole).
    pub path: PathBuf,
    #[command(flatten)]
    pub store: StoreArgs,
    /// The running service to take an SQLite backup through (`http://HOST:PORT`).
    /// Default: the settings' listen address, asked when the file is held
    /// by `chango serve`. Its token, if auth is on: `CHANGO_TOKEN` (designer).
    #[arg(long)]
    pub service: Option<String>,
}

/// Flags of `chango verify`.
#[derive(Debug, Clone, clap::Args)]
pub struct VerifyArgs {
    #[command(flatten)]
    pub store: StoreArgs,
}

/// `chango verify` found a record that does not match its hash (exit 1).
#[derive(Debug, thiserror::Error)]
#[error("verify: MISMATCH: {0}")]
pub struct VerifyFailed(pub audit::Mismatch);

fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// `chango verify`.
pub fn run_verify(args: VerifyArgs) -> Result<()> {
    let url = args.store.settings()?.database_url;
    let shown = redacted(&url);
    let started = Instant::now();
    let outcome = runtime()?
        .block_on(audit::audit_url(&url))
        .with_context(|| format!("verifying {shown}"))?;
    match outcome {
        Ok(counts) => {
            println!(
                "verify: ok: {counts} in {shown} ({:.2} s)",
                started.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Err(m) => Err(VerifyFailed(m).into()),
    }
}

/// `chango backup PATH`.
pub fn run_backup(args: BackupArgs) -> Result<()> {
    let settings = args.store.settings()?;
    let url = settings.database_url.clone();
    let started = Instant::now();
    let tmp = partial_path(&args.path)?;
    let _ = std::fs::remove_file(&tmp);
    let cleanup = Partial(tmp.clone());
    let how = match Backend::of_url(&url) {
        Some(Backend::Postgres) => pg_dump(&url, &tmp)?,
        Some(Backend::Sqlite) => {
            let how = match &args.service {
                Some(service) => from_service(service, &tmp)?,
                None => match vacuum_into(&url, &tmp) {
                    Ok(()) => format!("from {url} (VACUUM INTO)"),
                    Err(e) if format!("{e:#}").contains("database is locked") => {
                        let service = format!("http://{}", settings.listen);
                        eprintln!(
                            "backup: {url} is held by a running chango serve; asking it at {service}"
                        );
                        let _ = std::fs::remove_file(&tmp);
                        from_service(&service, &tmp)?
                    }
                    Err(e) => return Err(e),
                },
            };
            check_sqlite_file(&tmp)?;
            how
        }
        None => bail!("database_url {url:?}: must be postgres://…, sqlite://… or a file path"),
    };
    let bytes = std::fs::read(&tmp).with_context(|| format!("reading {}", tmp.display()))?;
    let sha = sha256_hex(&bytes);
    std::fs::File::open(&tmp)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("syncing {}", tmp.display()))?;
    std::fs::rename(&tmp, &args.path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), args.path.display()))?;
    std::mem::forget(cleanup);
    if let Some(dir) = args.path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
    println!(
        "backup: {} ({} bytes, sha256 {sha}) {how} in {:.2} s",
        args.path.display(),
        bytes.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Removes the partial file unless the backup got to its rename.
struct Partial(PathBuf);

impl Drop for Partial {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// `.NAME.partial-PID` beside `path`.
fn partial_path(path: &Path) -> Result<PathBuf> {
    let name = path
        .file_name()
        .with_context(|| format!("{}: a backup needs a file name", path.display()))?;
    let dir = path.parent().unwrap_or(Path::new(""));
    Ok(dir.join(format!(
        ".{}.partial-{}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// An SQLite file not held by a service: `VACUUM INTO` on a read-only
/// connection (one read transaction, so a consistent copy).
fn vacuum_into(url: &str, tmp: &Path) -> Result<()> {
    use sqlx::ConnectOptions;
    use std::str::FromStr;
    let url = normalize_url(url);
    let tmp = tmp.display().to_string();
    runtime()?.block_on(async {
        let mut conn = sqlx::sqlite::SqliteConnectOptions::from_str(&url)
            .with_context(|| format!("database_url {url:?}"))?
            .read_only(true)
            .create_if_missing(false)
            // A file the service holds stays locked: find that out at
            // once and ask the service instead.
            .busy_timeout(Duration::from_millis(100))
            .connect()
            .await
            .with_context(|| format!("opening {url}"))?;
        sqlx::query("VACUUM INTO $1")
            .bind(&tmp)
            .execute(&mut conn)
            .await
            .with_context(|| format!("VACUUM INTO {tmp}"))?;
        use sqlx::Connection;
        let _ = conn.close().await;
        anyhow::Ok(())
    })
}

/// The backup is an SQLite database that passes `PRAGMA integrity_check`.
fn check_sqlite_file(path: &Path) -> Result<()> {
    use sqlx::ConnectOptions;
    let mut head = [0u8; 16];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .with_context(|| format!("reading {}", path.display()))?;
    if &head != b"SQLite format 3\0" {
        bail!("{}: the backup is not an SQLite database", path.display());
    }
    runtime()?.block_on(async {
        let mut conn = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(path)
            .read_only(true)
            .connect()
            .await
            .with_context(|| format!("opening the backup {}", path.display()))?;
        let r: (String,) = sqlx::query_as("PRAGMA integrity_check")
            .fetch_one(&mut conn)
            .await?;
        use sqlx::Connection;
        let _ = conn.close().await;
        if r.0 != "ok" {
            bail!("{}: integrity_check says {:?}", path.display(), r.0);
        }
        anyhow::Ok(())
    })
}

/// Take the backup through the running service's `POST /v1/backup`,
/// checking the body against its `X-Chango-Backup-Sha256`.
fn from_service(service: &str, tmp: &Path) -> Result<String> {
    let authority = service
        .strip_prefix("http://")
        .with_context(|| format!("--service {service:?}: must be http://HOST:PORT"))?
        .trim_end_matches('/');
    let mut stream = TcpStream::connect(authority)
        .with_context(|| format!("connecting to the service at {service}"))?;
    stream.set_read_timeout(Some(Duration::from_secs(600)))?;
    let token = std::env::var("CHANGO_TOKEN").ok().filter(|t| !t.is_empty());
    let auth = token
        .map(|t| format!("Authorization: Bearer {t}\r\n"))
        .unwrap_or_default();
    write!(
        stream,
        "POST /v1/backup HTTP/1.1\r\nHost: {authority}\r\n{auth}Content-Length: 0\r\nConnection: close\r\n\r\n"
    )?;
    let mut raw = Vec::new();
    stream
        .read_to_end(&mut raw)
        .with_context(|| format!("reading the backup from {service}"))?;
    let (status, headers, body) =
        parse_response(&raw).with_context(|| format!("the answer of {service}/v1/backup"))?;
    if status != 200 {
        let text = String::from_utf8_lossy(&body);
        let message = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v["error"]["message"].as_str().map(str::to_string))
            .unwrap_or_else(|| text.trim().to_string());
        bail!("{service}/v1/backup answered {status}: {message}");
    }
    let claimed = headers
        .iter()
        .find(|(k, _)| k.eq_ignore_ascii_case("x-chango-backup-sha256"))
        .map(|(_, v)| v.clone())
        .context("the service sent no X-Chango-Backup-Sha256")?;
    let got = sha256_hex(&body);
    if got != claimed {
        bail!(
            "the backup from {service} arrived damaged: sha256 {got}, the service sent {claimed}"
        );
    }
    let mut f =
        std::fs::File::create(tmp).with_context(|| format!("creating {}", tmp.display()))?;
    f.write_all(&body)
        .and_then(|()| f.sync_all())
        .with_context(|| format!("writing {}", tmp.display()))?;
    Ok(format!("through the service at {service}"))
}

/// An HTTP answer: status, headers (name, value) and body.
type Answer = (u16, Vec<(String, String)>, Vec<u8>);

/// Status, headers and body of a whole HTTP/1.1 answer (Content-Length or
/// chunked, or to the end of the connection).
fn parse_response(raw: &[u8]) -> Result<Answer> {
    let end = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .context("no end of the header")?;
    let head = std::str::from_utf8(&raw[..end]).context("a header that is not UTF-8")?;
    let mut lines = head.split("\r\n");
    let status = lines
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|s| s.parse::<u16>().ok())
        .context("no status line")?;
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let header = |name: &str| {
        headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    };
    let rest = &raw[end + 4..];
    let body = if header("transfer-encoding").is_some_and(|v| v.contains("chunked")) {
        let mut out = Vec::new();
        let mut at = 0;
        loop {
            let nl = rest[at..]
                .windows(2)
                .position(|w| w == b"\r\n")
                .context("a chunk without its size line")?;
            let size_text = std::str::from_utf8(&rest[at..at + nl])?;
            let size = usize::from_str_radix(size_text.split(';').next().unwrap_or("").trim(), 16)
                .with_context(|| format!("chunk size {size_text:?}"))?;
            at += nl + 2;
            if size == 0 {
                break;
            }
            let chunk = rest
                .get(at..at + size)
                .context("the answer ended inside a chunk")?;
            out.extend_from_slice(chunk);
            at += size + 2;
        }
        out
    } else if let Some(n) = header("content-length") {
        let n: usize = n.parse().with_context(|| format!("Content-Length {n:?}"))?;
        rest.get(..n)
            .with_context(|| format!("the answer ended after {} of {n} bytes", rest.len()))?
            .to_vec()
    } else {
        rest.to_vec()
    };
    Ok((status, headers, body))
}

/// `pg_dump` of the database into `tmp` (custom format), or the line to run.
fn pg_dump(url: &str, tmp: &Path) -> Result<String> {
    let line = format!(
        "pg_dump --format=custom --no-owner --file BACKUP.dump '{}'",
        redacted(url)
    );
    let out = match std::process::Command::new("pg_dump")
        .arg("--format=custom")
        .arg("--no-owner")
        .arg("--file")
        .arg(tmp)
        .arg(url)
        .output()
    {
        Ok(out) => out,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!(
            "pg_dump is not installed (Debian: apt-get install postgresql-client, of the server's \
             major version or newer); run it where it is: {line}"
        ),
        Err(e) => return Err(e).context("running pg_dump"),
    };
    if !out.status.success() {
        bail!(
            "pg_dump failed ({}): {}; the line: {line}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(format!("from {} (pg_dump --format=custom)", redacted(url)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_are_read_whole_in_both_framings() {
        let fixed = b"HTTP/1.1 200 OK\r\ncontent-length: 5\r\nx-a: b\r\n\r\nhello";
        let (s, h, b) = parse_response(fixed).unwrap();
        assert_eq!((s, b.as_slice()), (200, &b"hello"[..]));
        assert_eq!(h[1], ("x-a".to_string(), "b".to_string()));
        let chunked = b"HTTP/1.1 409 Conflict\r\nTransfer-Encoding: chunked\r\n\r\n3\r\nabc\r\n2\r\nde\r\n0\r\n\r\n";
        let (s, _, b) = parse_response(chunked).unwrap();
        assert_eq!((s, b.as_slice()), (409, &b"abcde"[..]));
        let short = b"HTTP/1.1 200 OK\r\ncontent-length: 9\r\n\r\nhello";
        assert!(parse_response(short).is_err(), "a cut answer is an error");
    }

    #[test]
    fn the_partial_file_sits_beside_the_backup() {
        let p = partial_path(Path::new("/srv/b/chango.db")).unwrap();
        assert_eq!(p.parent(), Some(Path::new("/srv/b")));
        assert!(p
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(".chango.db.partial-"));
    }
}
