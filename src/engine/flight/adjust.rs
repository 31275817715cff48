//! Launch-slip and engine-out adjustments of a Chi Table (MODEL.md §8–9):
//! pure table transforms. Adjustments take a table and return a new one;
//! the original is never changed. Where the engine-out modification is
//! made (dh_eo, on the flight) is [`crate::flight::fly`]'s business; the
//! fit of its coefficients is the design layer's
//! ([`crate::design::engine_out_fit`]).

use super::chi_table::ChiTable;
use super::sim::Event;
use crate::error::CaseError;
use crate::models::case::{EngineOutCase, SlipBiasCase};
use crate::table::Table1D;

/// The row index from which the launch-slip bias applies: the
/// pitchover_start row; or, if the 1-ft rule dropped it (or the table came
/// from a CSV without event names), the first row that is no longer a
/// vertical-rise row, i.e. whose commanded (yaw, pitch, roll) differs from
/// the liftoff row's (psi_0, 90, phi_0) — vertical-rise rows carry those
/// angles verbatim.
fn first_pitchover_row(table: &ChiTable) -> usize {
    if let Some(i) = table
        .rows
        .iter()
        .position(|r| r.event == Event::PitchoverStart.name())
    {
        return i;
    }
    let first = &table.rows[0];
    // Exact comparison on purpose: vertical-rise rows hold the liftoff
    // angles bit for bit.
    #[allow(clippy::float_cmp)]
    table
        .rows
        .iter()
        .position(|r| {
            r.yaw_deg != first.yaw_deg
                || r.roll_deg != first.roll_deg
                || r.pitch_deg != first.pitch_deg
        })
        .unwrap_or(table.rows.len())
}

/// Launch slip (MODEL.md §8): every row from pitchover_start on gets
/// yaw + bias(s), linear in the slip table; vertical-rise rows keep the
/// liftoff attitude. A slip outside the table's range is an error.
pub fn apply_slip(
    table: &ChiTable,
    bias: Option<&SlipBiasCase>,
    slip_min: f64,
) -> Result<ChiTable, CaseError> {
    let field = "launch_slip_min";
    let bias = bias.ok_or_else(|| {
        CaseError::invalid(field, "the mission has no launch-slip yaw bias table")
    })?;
    let t = Table1D::new1(&bias.slip_min, &bias.bias_deg, "slip_min", "bias_deg")
        .map_err(|e| CaseError::table("mission.launch_slip_yaw_bias", e))?;
    let b = t.eval_covering(slip_min).ok_or_else(|| {
        CaseError::invalid(
            field,
            format!(
                "slip {slip_min} min is outside the yaw-bias table's range [{}, {}] min",
                t.x_min(),
                t.x_max()
            ),
        )
    })?[0];
    let mut out = table.clone();
    let from = first_pitchover_row(table);
    for r in out.rows.iter_mut().skip(from) {
        r.yaw_deg += b;
    }
    Ok(out)
}

/// Engine-out I-Loads (MODEL.md §9) at delta altitude `dh_eo_ft`: for rows
/// with dh > dh_eo, tau' = min(tau_max, tau n/(n - 1)) and
/// theta' = theta + c1 x + c2 x^2 with x = dh - dh_eo \[ft\]. No row is inserted.
pub fn apply_engine_out(
    table: &ChiTable,
    dh_eo_ft: f64,
    engine_count: u32,
    max_throttle_pct: f64,
    coefficients: &EngineOutCase,
) -> Result<ChiTable, CaseError> {
    if engine_count < 2 {
        return Err(CaseError::invalid(
            "engine_out_s",
            "an engine out needs at least two core engines",
        ));
    }
    if !dh_eo_ft.is_finite() {
        return Err(CaseError::invalid("engine_out_dh_ft", "must be finite"));
    }
    let n = engine_count as f64;
    let mut out = table.clone();
    for r in out
        .rows
        .iter_mut()
        .filter(|r| r.delta_altitude_ft > dh_eo_ft)
    {
        let x = r.delta_altitude_ft - dh_eo_ft;
        r.throttle_pct = max_throttle_pct.min(r.throttle_pct * n / (n - 1.0));
        r.pitch_deg += coefficients.c1_deg_per_ft * x + coefficients.c2_deg_per_ft2 * x * x;
    }
    Ok(out)
}
