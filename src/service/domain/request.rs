//! The design (and assessment) post: its wire shape, its checks, and the
//! engine case it becomes (docs/MODEL.md §11–§12). Everything is checked before
//! anything is stored; a refusal names the request field at fault.
//!
//! A post whose profile gives winds only (a wind profiler's report) takes
//! its atmosphere from a balloon version of the launch (`atmosphere_from`,
//! default the latest): the handler looks that version up in the store
//! ([`AtmosphereLookup`]) and [`DesignRequest::prepare_with`] puts the
//! profiler's winds on its environment
//! (`engine::environment::profiler`).

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::error::AppError;
use super::ids::check_id;
use super::missions::{LoadedMission, Missions};
pub use super::profile::AtmosphereSource;
use super::profile::ProfileInput;
use crate::engine::environment::measured::short_number;
use crate::engine::environment::warnings::{profile_warnings, ProfileWarning};
use crate::engine::environment::MeasuredProfileJson;
use crate::engine::models::case::Case;
use crate::engine::models::model::Model;
use crate::service::base::time::{format_utc, parse_rfc3339};

/// The balloon release.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BalloonRequest {
    /// The balloon's id: with the launch, the idempotency key of a design.
    pub id: String,
    /// Release time, RFC 3339.
    pub release_time: String,
}

/// The balloon version whose atmosphere a wind profiler's post uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtmosphereFrom {
    /// The version number (1 or more) of the post's launch.
    pub version: i64,
}

/// What the handler found for a post's atmosphere source.
#[derive(Debug, Clone)]
pub enum AtmosphereLookup {
    /// Not looked up: the post's JSON levels give thermodynamics, so it is
    /// a balloon's.
    NotNeeded,
    /// The post named no version and the launch has none.
    NoVersion {
        /// The launch.
        launch: String,
    },
    /// The balloon version to use.
    Found(Box<AtmosphereSource>),
}

/// Solver overrides (docs/MODEL.md §6 defaults otherwise).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverRequest {
    /// Relative function tolerance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ftol: Option<f64>,
    /// Absolute cost floor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost_tolerance: Option<f64>,
    /// Iteration limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_iterations: Option<u32>,
}

/// The body of `POST /v1/launches/{launch}/designs` (and of an assessment).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignRequest {
    /// Mission id (`GET /v1/missions`).
    pub mission: String,
    /// SRB propellant mean bulk temperature [deg F]; absent: the mission's
    /// default for the month.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pmbt_f: Option<f64>,
    /// The balloon release.
    pub balloon: BalloonRequest,
    /// The measured profile as JSON levels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<MeasuredProfileJson>,
    /// The measured profile as sounding text (any format of
    /// `engine::environment::formats`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sounding: Option<String>,
    /// Which sounding of a multi-sounding document: an IEM station id, an
    /// IGRA2 header's `YYYY MM DD HH`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sounding_pick: Option<String>,
    /// Launch month 1-12 (default: the release time's month, UTC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub month: Option<u8>,
    /// Wind blend fraction b toward the monthly mean, 0-1 (default: the mission's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blend_fraction: Option<f64>,
    /// Solver settings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverRequest>,
    /// The launch's planned time, RFC 3339: a release more than
    /// [`MAX_RELEASE_OFFSET_H`] from it is warned about.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned_launch_time: Option<String>,
    /// For a profile that gives winds only (a wind profiler's): the
    /// launch's version whose atmosphere it uses (default: the latest).
    /// Refused with a profile that gives thermodynamics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub atmosphere_from: Option<AtmosphereFrom>,
}

/// Largest offset of a balloon release from the planned launch time before
/// a warning, hours. Day-of-launch balloons are released in the last hours
/// before the window (the last about an hour before); winds decorrelate
/// over hours (MODEL.md §13.2's 3 h wind change already moves them several
/// m/s), so a release 6 h or more away is stale for that launch or carries
/// the wrong date.
pub const MAX_RELEASE_OFFSET_H: f64 = 6.0;

/// Largest offset of a wind profiler's scan from the release of the balloon
/// whose atmosphere it uses before a warning, hours. Pressure and
/// temperature aloft change more slowly than the wind (synoptic systems
/// move them over half a day), but the boundary layer's diurnal cycle and a
/// passing front change them within hours, and a balloon more than the
/// [`MAX_RELEASE_OFFSET_H`] that makes a balloon stale for a launch is as
/// stale for the profiler's atmosphere (or is another day's).
pub const MAX_ATMOSPHERE_AGE_H: f64 = MAX_RELEASE_OFFSET_H;

/// A checked request and the case it became.
#[derive(Debug, Clone)]
pub struct PreparedCase {
    /// The mission.
    pub mission: Arc<LoadedMission>,
    /// The month used.
    pub month: u8,
    /// The case.
    pub case: Case,
    /// Where it came from (stored with the version).
    pub provenance: Value,
}

fn finite_in(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, AppError> {
    if !v.is_finite() {
        return Err(AppError::invalid(
            field,
            format!("must be a finite number (got {v})"),
        ));
    }
    if v < lo || v > hi {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        return Err(AppError::invalid(
            field,
            format!(
                "must be within {}..{}{unit} (got {})",
                short_number(lo),
                short_number(hi),
                short_number(v)
            ),
        ));
    }
    Ok(v)
}

impl DesignRequest {
    /// Whether the post can be a wind profiler's (a profile that gives winds
    /// only), so that the handler must look up the atmosphere's version:
    /// with `atmosphere_from`, with sounding text (its content decides), or
    /// with JSON levels none of which gives a pressure, temperature or
    /// density.
    pub fn may_be_wind_only(&self) -> bool {
        if self.atmosphere_from.is_some() {
            return true;
        }
        match (&self.profile, &self.sounding) {
            (Some(p), None) => p.levels.iter().all(|l| {
                l.pressure_pa.is_none()
                    && l.pressure_hpa.is_none()
                    && l.temperature_k.is_none()
                    && l.temperature_c.is_none()
                    && l.density_kg_m3.is_none()
            }),
            (None, Some(_)) => true,
            _ => false,
        }
    }

    /// Check everything and build the engine case; `min_levels` is the
    /// fewest complete profile levels accepted. A post whose profile gives
    /// winds only is refused: see [`DesignRequest::prepare_with`].
    pub fn prepare(
        &self,
        missions: &Missions,
        min_levels: usize,
    ) -> Result<PreparedCase, AppError> {
        self.prepare_with(missions, min_levels, &AtmosphereLookup::NotNeeded)
    }

    /// Check everything and build the engine case; `min_levels` is the
    /// fewest complete levels (or, for a wind profiler's profile, levels
    /// with wind) accepted. A profile that gives winds only is put on the
    /// environment of `atmosphere`'s version (and refused, naming
    /// `atmosphere_from`, without one); `atmosphere_from` with a profile
    /// that gives thermodynamics is refused.
    pub fn prepare_with(
        &self,
        missions: &Missions,
        min_levels: usize,
        atmosphere: &AtmosphereLookup,
    ) -> Result<PreparedCase, AppError> {
        check_id("mission", &self.mission)?;
        let mission = missions.get(&self.mission).ok_or_else(|| {
            AppError::invalid(
                "mission",
                format!("unknown mission {:?} (see GET /v1/missions)", self.mission),
            )
        })?;
        check_id("balloon.id", &self.balloon.id)?;
        let release = parse_rfc3339(&self.balloon.release_time)
            .map_err(|e| AppError::invalid("balloon.release_time", e))?;
        let month = match self.month {
            Some(m) => {
                if !(1..=12).contains(&m) {
                    return Err(AppError::invalid(
                        "month",
                        format!("must be 1..12 (got {m})"),
                    ));
                }
                m
            }
            None => release.to_offset(time::UtcOffset::UTC).month() as u8,
        };
        let pmbt_given = match self.pmbt_f {
            Some(p) => Some(
                crate::engine::reference::check_pmbt_f(p)
                    .map_err(|e| AppError::from_case("", &e))?,
            ),
            None => None,
        };
        let blend = match self.blend_fraction {
            Some(b) => Some(finite_in("blend_fraction", b, 0.0, 1.0, "")?),
            None => None,
        };
        let mut mission_case = (*mission
            .for_month(month)
            .map_err(|e| AppError::from_case("mission", &e))?)
        .clone();
        if let Some(b) = blend {
            mission_case.wind_blend_fraction = b;
        }
        if let Some(s) = &self.solver {
            if let Some(v) = s.ftol {
                mission_case.solver.ftol = finite_in("solver.ftol", v, f64::MIN_POSITIVE, 1.0, "")?;
            }
            if let Some(v) = s.cost_tolerance {
                mission_case.solver.cost_tolerance =
                    finite_in("solver.cost_tolerance", v, 0.0, 1.0, "")?;
            }
            if let Some(v) = s.max_iterations {
                if !(1..=1000).contains(&v) {
                    return Err(AppError::invalid(
                        "solver.max_iterations",
                        format!("must be 1..=1000 (got {v})"),
                    ));
                }
                mission_case.solver.max_iterations = v;
            }
        }
        let profile = ProfileInput::of(
            self.profile.as_ref(),
            self.sounding.as_deref(),
            self.sounding_pick.as_deref(),
            min_levels,
        )?;
        let source = self.atmosphere_source(&profile, atmosphere)?;
        let (pmbt_f, pmbt_source) = match (pmbt_given, source) {
            (Some(p), _) => (p, "request".to_string()),
            // The PMBT measured with the balloon (or the default it got) is
            // newer than the month's default.
            (None, Some(s)) => (
                s.environment.pmbt_f,
                format!("the atmosphere's version {}", s.version),
            ),
            (None, None) => (
                mission
                    .data
                    .default_pmbt_f(month)
                    .map_err(|e| AppError::from_case("", &e))?,
                "mission default for the month".to_string(),
            ),
        };
        let release_utc = format_utc(release);
        let mut warnings = profile_warnings(&profile.measured);
        if let Some(planned) = &self.planned_launch_time {
            let planned =
                parse_rfc3339(planned).map_err(|e| AppError::invalid("planned_launch_time", e))?;
            let offset_h = (release - planned).as_seconds_f64() / 3600.0;
            if offset_h.abs() > MAX_RELEASE_OFFSET_H {
                warnings.push(ProfileWarning {
                    code: "release_time_far_from_planned".into(),
                    message: format!(
                        "the balloon was released {} h {} the planned launch time {} (more than {MAX_RELEASE_OFFSET_H} h)",
                        short_number(offset_h.abs()),
                        if offset_h < 0.0 { "before" } else { "after" },
                        format_utc(planned)
                    ),
                });
            }
        }
        if let Some(s) = source {
            if let Some(w) = atmosphere_age_warning(release, s) {
                warnings.push(w);
            }
        }
        let environment = match source {
            None => profile.prepare(&mission_case, pmbt_f, &self.balloon.id, &release_utc)?,
            Some(s) => profile.prepare_profiler(
                &mission_case,
                pmbt_f,
                &self.balloon.id,
                &release_utc,
                s,
            )?,
        };
        let case = Case {
            vehicle: mission.data.vehicle.clone(),
            mission: mission_case,
            environment,
        };
        // The engine's own checks: a case error names the case field.
        Model::from_case(&case).map_err(|e| AppError::from_case("case", &e))?;
        let provenance = json!({
            "mission": mission.data.id,
            "mission_source": mission.source,
            "month": month,
            "pmbt_f": pmbt_f,
            "pmbt_source": pmbt_source,
            "balloon_id": self.balloon.id,
            "release_time": release_utc,
            "profile": profile.kind.name(),
            "profile_kind": if source.is_some() { "wind_profiler" } else { "balloon" },
            "winds_from": source.map(|_| json!({
                "kind": "wind_profiler",
                "id": self.balloon.id,
                "time": release_utc,
            })),
            "atmosphere_from": source.map(|s| s.provenance()),
            "warnings": warnings,
            "service": concat!("chango ", env!("CARGO_PKG_VERSION")),
        });
        Ok(PreparedCase {
            mission,
            month,
            case,
            provenance,
        })
    }

    /// The atmosphere's source for `profile`: none for a balloon's profile
    /// (refusing `atmosphere_from` with it), the looked-up version for a
    /// profile that gives winds only (refusing one without it, or one
    /// designed for another mission).
    fn atmosphere_source<'a>(
        &self,
        profile: &ProfileInput,
        atmosphere: &'a AtmosphereLookup,
    ) -> Result<Option<&'a AtmosphereSource>, AppError> {
        if !profile.measured.is_wind_only() {
            if self.atmosphere_from.is_some() {
                let at = profile
                    .measured
                    .first_thermodynamic_level()
                    .map(|(i, field)| {
                        let o = profile.measured.origin.get(i).map_or(i, |o| o.index);
                        format!(" (levels[{o}] gives {field})")
                    })
                    .unwrap_or_default();
                return Err(AppError::invalid(
                    "atmosphere_from",
                    format!(
                        "only with a profile that gives winds only (a wind profiler's): this profile \
                         gives pressure or temperature{at}, so it is a balloon's and brings its own \
                         atmosphere"
                    ),
                ));
            }
            return Ok(None);
        }
        let source = match atmosphere {
            AtmosphereLookup::Found(s) => s,
            AtmosphereLookup::NoVersion { launch } => {
                return Err(AppError::invalid(
                    "atmosphere_from",
                    format!(
                        "missing: the profile gives winds only (no level has a pressure or \
                         temperature: a wind profiler's report), so its atmosphere comes from a \
                         balloon version of the launch, by default the latest, and launch {launch} \
                         has no version yet: post a balloon first (a balloon whose design is still \
                         queued or running has no version until it succeeds)"
                    ),
                ))
            }
            AtmosphereLookup::NotNeeded => {
                return Err(AppError::invalid(
                    "atmosphere_from",
                    "missing: the profile gives winds only (no level has a pressure or \
                     temperature: a wind profiler's report); name the balloon version whose \
                     atmosphere it uses with {\"version\": N}",
                ))
            }
        };
        if let Some(m) = &source.mission {
            if *m != self.mission {
                return Err(AppError::invalid(
                    "atmosphere_from.version",
                    format!(
                        "version {} was designed for mission {m:?}, not {:?}: a profiler's winds \
                         take the atmosphere of a balloon of the same mission",
                        source.version, self.mission
                    ),
                ));
            }
        }
        Ok(Some(source))
    }
}

/// The warning for a profiler scan more than [`MAX_ATMOSPHERE_AGE_H`] from
/// the release of the balloon whose atmosphere it uses.
fn atmosphere_age_warning(
    scan: time::OffsetDateTime,
    source: &AtmosphereSource,
) -> Option<ProfileWarning> {
    let released = parse_rfc3339(source.release_time.as_deref()?).ok()?;
    let offset_h = (scan - released).as_seconds_f64() / 3600.0;
    (offset_h.abs() > MAX_ATMOSPHERE_AGE_H).then(|| ProfileWarning {
        code: "atmosphere_far_from_winds".into(),
        message: format!(
            "the profiler's scan is {} h {} the release of balloon {} (version {}) whose \
             atmosphere it uses (more than {MAX_ATMOSPHERE_AGE_H} h)",
            short_number(offset_h.abs()),
            if offset_h < 0.0 { "before" } else { "after" },
            source.balloon_id,
            source.version
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::models::case::{AtmosphereCase, EnvironmentCase, WindCase};

    fn source(release_time: Option<&str>) -> AtmosphereSource {
        AtmosphereSource {
            version: 4,
            requested: None,
            via_version: None,
            balloon_id: "B-7".into(),
            release_time: release_time.map(str::to_string),
            mission: None,
            environment: EnvironmentCase {
                pmbt_f: 70.0,
                atmosphere: AtmosphereCase {
                    altitude_m: vec![],
                    pressure_pa: vec![],
                    density_kg_m3: vec![],
                    temperature_k: vec![],
                },
                wind: WindCase {
                    altitude_m: vec![],
                    north_m_s: vec![],
                    east_m_s: vec![],
                },
                provenance: None,
            },
            environment_sha256: String::new(),
            chi_table_sha256: String::new(),
        }
    }

    #[test]
    fn a_scan_far_from_its_balloon_is_warned_about() {
        let scan = parse_rfc3339("1999-05-04T07:00:00Z").unwrap();
        // 7 h after the release: more than MAX_ATMOSPHERE_AGE_H (6 h).
        let w = atmosphere_age_warning(scan, &source(Some("1999-05-04T00:00:00Z"))).unwrap();
        assert_eq!(w.code, "atmosphere_far_from_winds");
        assert!(
            w.message
                .contains("7 h after the release of balloon B-7 (version 4)"),
            "{}",
            w.message
        );
        // 5 h: within it; no release time recorded: nothing to compare.
        assert!(atmosphere_age_warning(scan, &source(Some("1999-05-04T02:00:00Z"))).is_none());
        assert!(atmosphere_age_warning(scan, &source(None)).is_none());
    }
}
