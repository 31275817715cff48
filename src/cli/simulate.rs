//! `chango simulate`: one simulation at a design point.

use std::time::Instant;

use anyhow::Result;
use clap::Args;

use crate::engine::flight::sim::{simulate, Guidance, NoRecorder, RunOptions};
use crate::engine::models::model::Model;

use super::CaseSource;

// The flags of `chango simulate` (its help text is on the subcommand).
#[derive(Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    source: CaseSource,
    /// Launch azimuth in deg (default: the case's initial guess).
    #[arg(long, allow_negative_numbers = true)]
    azimuth: Option<f64>,
    /// Initial pitchover rate in deg/s (default: the case's initial guess).
    #[arg(long = "pitch-rate", allow_negative_numbers = true)]
    pitch_rate: Option<f64>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Run one simulation and print its events and separation state.
pub fn run(args: SimulateArgs) -> Result<()> {
    let SimulateArgs {
        source,
        azimuth,
        pitch_rate,
        json,
    } = args;
    let case = source.load()?;
    let model = Model::from_case(&case)?;
    let g = &case.mission.initial_guess;
    let az = azimuth.unwrap_or(g.launch_azimuth_deg);
    let pr = pitch_rate.unwrap_or(g.pitch_rate_deg_s);
    let t0 = Instant::now();
    let out = simulate(
        &model,
        Guidance::Phases {
            launch_azimuth_deg: az,
            pitch_rate_deg_s: pr,
        },
        &RunOptions::default(),
        &mut NoRecorder,
    )?;
    let wall = t0.elapsed().as_secs_f64();
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "launch_azimuth_deg": az, "pitch_rate_deg_s": pr,
                "events": out.events, "separation": out.separation,
                "derivative_evaluations": out.derivative_evaluations,
            }))?
        );
    } else {
        println!("design point: launch azimuth {az} deg, pitch rate {pr} deg/s");
        for e in &out.events {
            println!(
                "  {:<20} t = {:10.6} s since ignition, {:10.6} s since liftoff, dh {:10.3} m",
                e.event.name(),
                e.time_s,
                e.time_since_liftoff_s,
                e.delta_altitude_m
            );
        }
        let s = &out.separation;
        println!(
            "separation: hdot {:.4} m/s, heading {:.6} deg, h {:.1} m (dh {:.1} ft), v_rel {:.2} m/s, v_inertial {:.2} m/s, fpa {:.3} deg, Mach {:.3}, q {:.1} Pa, mass {:.0} kg",
            s.altitude_rate_m_s, s.heading_deg, s.altitude_m, s.delta_altitude_ft,
            s.earth_relative_speed_m_s, s.inertial_speed_m_s, s.flight_path_angle_deg,
            s.mach, s.dynamic_pressure_pa, s.mass_kg
        );
        println!(
            "wall time: {:.3} ms ({} derivative evaluations)",
            wall * 1e3,
            out.derivative_evaluations
        );
    }
    Ok(())
}
