//! The 3-DOF boost-stage simulation: phases, attitude laws, events and
//! fixed-step RK4 (MODEL.md §4, §5).
//!
//! The clock `t` is time since SRB ignition. The vehicle sits on the pad
//! until liftoff (precomputed in the model), then the state (ECI position,
//! velocity, mass) is integrated on the grid t_lo + k h with steps split at
//! every event. The attitude law in force at the start of a step is used
//! for the whole step; the state at an event belongs to the phase that
//! starts there.

use std::cell::Cell;

use crate::constants::{wrap180_deg, wrap360_deg, M_PER_FT, OMEGA_E_RAD_S};
use crate::error::{CaseError, FailureCause, RunFailure, SimError};
use crate::geometry::frames::{
    ecef_to_eci, rotation_from_trig, Body, Ecef, Eci, Euler321, Launch, Rotation, Vector,
};
use crate::geometry::geodesy::{Geodetic, GeodeticTrig};
use crate::geometry::gravity::j2_gravity;
use crate::models::atmosphere::AirState;
use crate::models::model::Model;
use crate::models::propulsion::{Pad, PreLiftoffThrottle};

/// Events of a run, in the names the Chi Table uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Event {
    /// Thrust reaches weight.
    Liftoff,
    /// Tower clear: pitchover and roll program start.
    PitchoverStart,
    /// t_lo + t_1: the alpha/beta ramp starts.
    RampStart,
    /// t_lo + t_2: zero alpha/beta.
    GravityTurnStart,
    /// One core engine lost (only when flying with an engine out).
    EngineOut,
    /// The run ends.
    SrbSeparation,
}

impl Event {
    /// The event's name as written in the Chi Table.
    pub fn name(&self) -> &'static str {
        match self {
            Event::Liftoff => "liftoff",
            Event::PitchoverStart => "pitchover_start",
            Event::RampStart => "ramp_start",
            Event::GravityTurnStart => "gravity_turn_start",
            Event::EngineOut => "engine_out",
            Event::SrbSeparation => "srb_separation",
        }
    }
}

/// A commanded attitude and throttle from a flight table at a delta altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableCommand {
    /// Commanded attitude from L.
    pub attitude: Euler321,
    /// Commanded core throttle \[%\].
    pub throttle_pct: f64,
}

/// Open-loop guidance from a table in delta altitude (MODEL.md §10).
pub trait TableGuidance: Sync {
    /// The command at `dh_m` (linear in dh, end-held).
    fn command(&self, dh_m: f64) -> TableCommand;
    /// Throttle before liftoff (the first row's).
    fn initial_throttle_pct(&self) -> f64;
}

/// How the vehicle is steered.
#[derive(Clone, Copy)]
pub enum Guidance<'a> {
    /// The phase sequence of MODEL.md §5.3 at a design point.
    Phases {
        /// Launch azimuth psi_L \[deg\].
        launch_azimuth_deg: f64,
        /// Pitchover rate thetadot \[deg/s\].
        pitch_rate_deg_s: f64,
    },
    /// Attitude and throttle interpolated from a table in dh (MODEL.md §10).
    Table(&'a dyn TableGuidance),
}

/// The table flown after an engine out (MODEL.md §9): the flight software
/// modifies its table when the engine fails, knowing only where the vehicle
/// is then. The simulation asks for it once, at t_eo.
pub trait EngineOutGuidance: Sync {
    /// The guidance flown from the engine out on, given the flight's delta
    /// altitude at t_eo \[m\].
    fn after_engine_out(&self, dh_eo_m: f64) -> Result<Box<dyn TableGuidance>, CaseError>;
}

/// Options of one run.
#[derive(Clone, Copy, Default)]
pub struct RunOptions<'a> {
    /// One core engine stops at this time since liftoff \[s\] (MODEL.md §9).
    pub engine_out_since_liftoff_s: Option<f64>,
    /// With table guidance and an engine out: the table flown from t_eo on
    /// (the step is split at t_eo, so nothing of it is seen before). `None`
    /// keeps flying the same table (a what-if: the engine lost, the table
    /// unmodified).
    pub engine_out_guidance: Option<&'a dyn EngineOutGuidance>,
    /// Continue a table flight from a [`Checkpoint`] (an earlier run's
    /// state at its engine out) instead of flying from liftoff. The run
    /// then flies this run's table guidance from the checkpoint on, with
    /// the checkpoint's engines; no engine out may be given.
    pub resume: Option<&'a Checkpoint>,
    /// A phase-guidance flight's vertical rise, flown once for its model
    /// ([`VerticalRise::fly`]): the run starts its pitchover from there
    /// instead of flying the rise again. No design variable acts before
    /// pitchover (MODEL.md §5.3), so the run is the same to the bit. Only
    /// for phase guidance from liftoff with no engine out.
    pub vertical_rise: Option<&'a VerticalRise>,
}

impl std::fmt::Debug for RunOptions<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field(
                "engine_out_since_liftoff_s",
                &self.engine_out_since_liftoff_s,
            )
            .field(
                "engine_out_guidance",
                &self
                    .engine_out_guidance
                    .map(|_| "table after the engine out"),
            )
            .field("resume", &self.resume)
            .field(
                "vertical_rise",
                &self.vertical_rise.map(|v| v.pitchover_time_s),
            )
            .finish()
    }
}

/// A table flight's state at a step boundary (its engine out), enough to
/// continue it exactly as the run itself would have gone on: the same grid,
/// the same events, the same liftoff and separation times. Made only by
/// [`simulate`] (see [`RunOutput::engine_out_checkpoint`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    time_s: f64,
    state: State,
    engines: u32,
    grid_index: u64,
    liftoff_time_s: f64,
    separation_time_s: f64,
    events: Vec<EventTime>,
}

impl Checkpoint {
    /// Time since SRB ignition \[s\].
    pub fn time_s(&self) -> f64 {
        self.time_s
    }
    /// Time since liftoff \[s\].
    pub fn time_since_liftoff_s(&self) -> f64 {
        self.time_s - self.liftoff_time_s
    }
    /// The vehicle state.
    pub fn state(&self) -> &State {
        &self.state
    }
    /// Core engines running from here on.
    pub fn engines(&self) -> u32 {
        self.engines
    }
    /// Events up to and including the checkpoint's.
    pub fn events(&self) -> &[EventTime] {
        &self.events
    }
    /// Delta altitude at the checkpoint \[m\] (its event's).
    pub fn delta_altitude_m(&self) -> f64 {
        self.events.last().map_or(0.0, |e| e.delta_altitude_m)
    }
}

/// A phase-guidance flight from liftoff to pitchover start (tower clear),
/// which is the same for every launch azimuth and pitch rate of one model:
/// the vertical rise holds the liftoff attitude and the roll program starts
/// at pitchover (MODEL.md §5.2, §5.3). Flown once by [`VerticalRise::fly`]
/// and given to each run of the model through [`RunOptions::vertical_rise`],
/// which then starts at pitchover with everything the rise left: its
/// state, grid position, events, evaluation count and recorded samples.
#[derive(Debug, Clone)]
pub struct VerticalRise {
    /// The model's liftoff time and mass, to check a run is of it.
    liftoff: (u64, u64),
    pitchover_time_s: f64,
    state: State,
    grid_index: u64,
    derivative_evaluations: u64,
    events: Vec<EventTime>,
    /// Every sample the rise recorded (a run gives its recorder those an
    /// event's or a whole second's, and the rest if it wants every step).
    samples: Vec<Sample>,
    /// The terms of the dynamics that depend on time alone, at every
    /// step's midpoint and end on the grid from pitchover to separation:
    /// the same for every run of the model that starts from this rise.
    grid: Vec<GridTerms>,
}

impl VerticalRise {
    /// The model's vertical rise, or `None` when there is none to share:
    /// no tower (pitchover at liftoff), a run that fails before tower clear,
    /// a time event at or before it, or tower clear on a grid time (the
    /// run then carries on from the step's end, which this does not keep).
    pub fn fly(model: &Model) -> Option<VerticalRise> {
        let g = model.case.mission.initial_guess;
        let guidance = Guidance::Phases {
            launch_azimuth_deg: g.launch_azimuth_deg,
            pitch_rate_deg_s: g.pitch_rate_deg_s,
        };
        let mut capture = Trajectory {
            every_step: true,
            samples: Vec::new(),
        };
        match run(
            model,
            guidance,
            &RunOptions::default(),
            &mut capture,
            Stop::AtPitchover,
        ) {
            Ok(Flown::Rise(mut rise)) => {
                rise.samples = capture.samples;
                rise.grid = time_grid(model, guidance, &rise);
                Some(rise)
            }
            _ => None,
        }
    }

    /// Pitchover start \[s since ignition\].
    pub fn pitchover_time_s(&self) -> f64 {
        self.pitchover_time_s
    }
}

/// Where [`run`] stops.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Stop {
    AtSeparation,
    AtPitchover,
}

/// What [`run`] flew.
enum Flown {
    Whole(RunOutput),
    Rise(VerticalRise),
    /// [`Stop::AtPitchover`] with no rise to share.
    NoRise,
}

/// The vehicle state integrated after liftoff.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Position \[m\], ECI.
    pub r: Vector<Eci>,
    /// Inertial velocity \[m/s\], ECI.
    pub v: Vector<Eci>,
    /// Mass \[kg\].
    pub mass_kg: f64,
}

impl State {
    fn is_finite(&self) -> bool {
        self.r.is_finite() && self.v.is_finite() && self.mass_kg.is_finite()
    }
    /// s + h d.
    pub fn add_scaled(&self, d: &Deriv, h: f64) -> State {
        State {
            r: self.r + d.r_dot * h,
            v: self.v + d.v_dot * h,
            mass_kg: self.mass_kg + d.m_dot * h,
        }
    }
}

/// The time derivative of a [`State`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deriv {
    /// dr/dt = v.
    pub r_dot: Vector<Eci>,
    /// dv/dt.
    pub v_dot: Vector<Eci>,
    /// dm/dt.
    pub m_dot: f64,
}

/// One classical RK4 step of length `dt` from (t, s), given k1 = f(t, s)
/// (MODEL.md §5.4): the integrator's reference form. The simulation's own
/// step (`Dynamics::rk4`) computes the same sums in an order that overlaps
/// the stages, and is tested against this one to the bit.
#[inline(always)]
pub fn rk4_step<E>(
    t: f64,
    s: &State,
    k1: &Deriv,
    dt: f64,
    mut f: impl FnMut(f64, &State) -> Result<Deriv, E>,
) -> Result<State, E> {
    let half = 0.5 * dt;
    let k2 = f(t + half, &s.add_scaled(k1, half))?;
    let k3 = f(t + half, &s.add_scaled(&k2, half))?;
    let k4 = f(t + dt, &s.add_scaled(&k3, dt))?;
    let sixth = dt / 6.0;
    Ok(State {
        r: s.r + (k1.r_dot + (k2.r_dot + k3.r_dot) * 2.0 + k4.r_dot) * sixth,
        v: s.v + (k1.v_dot + (k2.v_dot + k3.v_dot) * 2.0 + k4.v_dot) * sixth,
        mass_kg: s.mass_kg + (k1.m_dot + 2.0 * (k2.m_dot + k3.m_dot) + k4.m_dot) * sixth,
    })
}

/// Everything a recorder can see at one step boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time since SRB ignition \[s\].
    pub time_s: f64,
    /// Time since liftoff \[s\].
    pub time_since_liftoff_s: f64,
    /// The event that fired here, if this sample is an event's.
    pub event: Option<Event>,
    /// True for the sample of a whole second since liftoff.
    pub whole_second: bool,
    /// Height above the ellipsoid \[m\].
    pub altitude_m: f64,
    /// Delta altitude since liftoff \[m\].
    pub delta_altitude_m: f64,
    /// Commanded attitude (from L) under the law in force from this instant.
    pub attitude: Euler321,
    /// Commanded core throttle \[%\].
    pub throttle_pct: f64,
    /// Angle of attack \[rad\].
    pub alpha_rad: f64,
    /// Sideslip \[rad\].
    pub beta_rad: f64,
    /// Total angle of attack \[rad\].
    pub alpha_total_rad: f64,
    /// Mach number.
    pub mach: f64,
    /// Dynamic pressure \[Pa\].
    pub dynamic_pressure_pa: f64,
    /// Mass \[kg\].
    pub mass_kg: f64,
    /// Delivered thrust \[N\].
    pub thrust_n: f64,
    /// Air-relative speed \[m/s\].
    pub airspeed_m_s: f64,
}

/// Receives samples at step boundaries.
pub trait Recorder {
    /// True when the recorder wants samples at every step boundary (not
    /// only at events and whole seconds).
    fn every_step(&self) -> bool {
        false
    }
    /// Called at every recorded boundary.
    fn record(&mut self, sample: &Sample);
}

/// A recorder that keeps nothing (the design loop).
#[derive(Debug, Default, Clone, Copy)]
pub struct NoRecorder;

impl Recorder for NoRecorder {
    fn record(&mut self, _sample: &Sample) {}
}

/// A recorder that keeps every sample it is given.
#[derive(Debug, Default, Clone)]
pub struct Trajectory {
    /// Keep every step boundary, not only events and whole seconds.
    pub every_step: bool,
    /// The samples, in time order.
    pub samples: Vec<Sample>,
}

impl Recorder for Trajectory {
    fn every_step(&self) -> bool {
        self.every_step
    }
    fn record(&mut self, sample: &Sample) {
        self.samples.push(*sample);
    }
}

/// One event's time and place.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EventTime {
    /// Which event.
    pub event: Event,
    /// Time since SRB ignition \[s\].
    pub time_s: f64,
    /// Time since liftoff \[s\].
    pub time_since_liftoff_s: f64,
    /// Delta altitude \[m\].
    pub delta_altitude_m: f64,
}

/// The separation state (MODEL.md §5.5).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SeparationState {
    /// Time since liftoff \[s\].
    pub time_since_liftoff_s: f64,
    /// Time since SRB ignition \[s\].
    pub time_since_ignition_s: f64,
    /// Altitude rate hdot = -v_D (Earth-relative) \[m/s\].
    pub altitude_rate_m_s: f64,
    /// Heading atan2(v_E, v_N) in [0, 360) \[deg\].
    pub heading_deg: f64,
    /// Height above the ellipsoid \[m\].
    pub altitude_m: f64,
    /// Delta altitude \[m\].
    pub delta_altitude_m: f64,
    /// Delta altitude \[ft\].
    pub delta_altitude_ft: f64,
    /// Earth-relative speed \[m/s\].
    pub earth_relative_speed_m_s: f64,
    /// Inertial speed \[m/s\].
    pub inertial_speed_m_s: f64,
    /// Earth-relative flight-path angle \[deg\].
    pub flight_path_angle_deg: f64,
    /// Mach number.
    pub mach: f64,
    /// Dynamic pressure \[Pa\].
    pub dynamic_pressure_pa: f64,
    /// Mass \[kg\].
    pub mass_kg: f64,
    /// Geodetic latitude \[deg\].
    pub latitude_deg: f64,
    /// Longitude \[deg\].
    pub longitude_deg: f64,
}

/// What a run returns.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutput {
    /// Event times, in order.
    pub events: Vec<EventTime>,
    /// The state at SRB separation.
    pub separation: SeparationState,
    /// Derivative evaluations made.
    pub derivative_evaluations: u64,
    /// With table guidance and an engine out: the state at t_eo (engines
    /// already reduced), from which [`RunOptions::resume`] continues.
    pub engine_out_checkpoint: Option<Checkpoint>,
}

impl RunOutput {
    /// The time (since ignition) of an event, if it happened.
    pub fn event_time_s(&self, e: Event) -> Option<f64> {
        self.events.iter().find(|x| x.event == e).map(|x| x.time_s)
    }
}

/// The roll program of MODEL.md §5.2.
#[derive(Debug, Clone, Copy)]
struct RollProgram {
    t_po: f64,
    phi_s: f64,
    d: f64,
    tau: f64,
    /// sin, cos of the final roll phi_s + d.
    end_sc: [f64; 2],
}

impl RollProgram {
    fn new(t_po: f64, phi_s: f64, d: f64, tau: f64) -> Self {
        RollProgram {
            t_po,
            phi_s,
            d,
            tau,
            end_sc: (phi_s + d).sin_cos().into(),
        }
    }

    /// phi(t) and its (sin, cos). Once the remaining roll delta = d e is
    /// small, sin/cos come from the final roll's by the angle-difference
    /// identity with the small-angle series (the same values to an ulp,
    /// without a libm call on most of the flight).
    #[cfg(test)]
    fn roll_sin_cos(&self, t: f64) -> (f64, [f64; 2]) {
        self.roll_from_decay(self.decay(t))
    }

    /// exp(-(t - t_po)/tau): the part of the roll program that depends on
    /// time alone (the same for every launch azimuth).
    #[inline]
    fn decay(&self, t: f64) -> f64 {
        (-(t - self.t_po) / self.tau).exp()
    }

    /// phi and its (sin, cos) from the decay e = [`RollProgram::decay`].
    #[inline]
    fn roll_from_decay(&self, e: f64) -> (f64, [f64; 2]) {
        let phi = self.phi_s + self.d * (1.0 - e);
        let delta = self.d * e;
        if delta.abs() < 0.02 {
            let (sd, cd) = small_angle_sin_cos(delta);
            let [s1, c1] = self.end_sc;
            (phi, [s1 * cd - c1 * sd, c1 * cd + s1 * sd])
        } else {
            (phi, phi.sin_cos().into())
        }
    }
}

/// The attitude law in force.
#[derive(Debug, Clone, Copy)]
enum Law {
    VerticalRise,
    Pitchover,
    Ramp { alpha1: f64, beta1: f64 },
    GravityTurn,
    Table,
}

/// Per-run constants of the dynamics, and a cache of the terms that
/// depend on time alone (RK4 evaluates each time twice: k2/k3 share
/// t + h/2, and k4's t + h is the next step's k1).
struct Dynamics<'a> {
    model: &'a Model,
    guidance: Guidance<'a>,
    /// The table flown from the engine out on, once it has happened (it
    /// then replaces the table of `guidance`).
    after_engine_out: Option<Box<dyn TableGuidance>>,
    t_lo: f64,
    h_lo: f64,
    eci_to_launch: Rotation<Eci, Launch>,
    psi_l: f64,
    psi_l_sc: [f64; 2],
    thetadot: f64,
    roll: Option<RollProgram>,
    t1_abs: f64,
    t2_abs: f64,
    /// Segment hint of the throttle schedule.
    throttle_hint: Cell<usize>,
    /// Segment hints of the SRB thrust/flow and core thrust/flow tables.
    srb_hints: [Cell<usize>; 2],
    core_hints: [Cell<usize>; 2],
    /// True while pitchover is the law (time terms then include its pitch).
    in_pitchover: Cell<bool>,
    /// Segment hints: atmosphere, wind.
    hints: [Cell<usize>; 2],
    /// Segment hints of the C_A and base-force tables.
    aero_hints: [Cell<usize>; 2],
    /// The shared vertical rise's time grid (empty when there is none),
    /// and the index of the entry last taken from it.
    grid: &'a [GridTerms],
    grid_cursor: Cell<usize>,
}

/// The terms of the dynamics that depend on time alone and not on the
/// design point, at one time `key` (the bits of t): what a
/// [`VerticalRise`] tabulates on the grid once for all the runs of its model.
#[derive(Debug, Clone, Copy)]
struct GridTerms {
    key: u64,
    /// sin, cos of omega_E (t - t_lo).
    earth: [f64; 2],
    /// The roll program's exp(-(t - t_po)/tau) (NaN before pitchover).
    roll_decay: f64,
    srb_thrust_vac_n: f64,
    srb_flow_kg_s: f64,
    throttle_pct: f64,
    core_thrust_vac_n: f64,
    core_flow_kg_s: f64,
}

/// The grid entries of a rise: the end of the step it ended in, then for
/// every whole step to separation (t_k = t_lo + k h) its midpoint
/// t_k + (t_{k+1} - t_k)/2 and its end t_{k+1}, computed as a run computes
/// them (the same expressions on the same times, so a run reading them gets
/// the bits it would compute).
fn time_grid(model: &Model, guidance: Guidance<'_>, rise: &VerticalRise) -> Vec<GridTerms> {
    let mission = &model.mission;
    let t_lo = model.liftoff.time_s;
    let mut d = Dynamics::new(model, guidance, t_lo, 0.0, 0.0);
    // The roll program's decay depends only on t_po and tau.
    d.roll = Some(RollProgram::new(
        rise.pitchover_time_s,
        0.0,
        0.0,
        mission.roll_time_constant_s,
    ));
    let h = mission.step_s;
    let t_sep = model.separation_time_s;
    let mut k = rise.grid_index + 1;
    // The end of the step the rise ended in (the run flies its rest).
    let mut out = vec![d.shared_terms(t_lo + k as f64 * h)];
    loop {
        let t = t_lo + k as f64 * h;
        if t >= t_sep {
            break;
        }
        let t_end = t_lo + (k + 1) as f64 * h;
        let dt = t_end - t;
        out.push(d.shared_terms(t + 0.5 * dt));
        out.push(d.shared_terms(t_end));
        k += 1;
    }
    out
}

/// sin and cos of an angle; the Earth's rotation since liftoff is below
/// 0.02 rad for any boost flight, where the Taylor series to x^7 / x^8 is
/// exact to well below one ulp (next terms x^9/9! < 1.5e-21 relative);
/// larger angles go to libm.
#[inline]
fn small_angle_sin_cos(x: f64) -> (f64, f64) {
    if x.abs() < 0.02 {
        let x2 = x * x;
        let s = x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0)));
        let c = 1.0 - x2 / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0)));
        (s, c)
    } else {
        x.sin_cos()
    }
}

/// Terms of the dynamics that depend on time alone.
#[derive(Debug, Clone, Copy, Default)]
struct TimeTerms {
    t: f64,
    /// sin, cos of omega_E (t - t_lo).
    earth: [f64; 2],
    roll: f64,
    roll_sc: [f64; 2],
    /// Pitchover pitch and its sin, cos.
    pitch: f64,
    pitch_sc: [f64; 2],
    srb_thrust_vac_n: f64,
    srb_flow_kg_s: f64,
    throttle_pct: f64,
    core_thrust_vac_n: f64,
    core_flow_kg_s: f64,
}

/// The commanded attitude of one evaluation: the sin/cos pairs the DCM
/// needs, and the data to recover the commanded angles when recording.
#[derive(Debug, Clone, Copy)]
struct Attitude {
    yaw: [f64; 2],
    pitch: [f64; 2],
    roll: [f64; 2],
    form: AngleForm,
}

#[derive(Debug, Clone, Copy)]
enum AngleForm {
    Known(Euler321),
    /// MODEL.md 5.3: psi = atan2(v2, v1) - asin(A2/rho),
    /// theta = atan2(A3, A1) - atan2(v3, hh).
    Closed {
        v1: f64,
        v2: f64,
        v3: f64,
        x: f64,
        a1: f64,
        a3: f64,
        hh: f64,
        roll: f64,
    },
}

impl AngleForm {
    fn angles(&self) -> Euler321 {
        match *self {
            AngleForm::Known(e) => e,
            AngleForm::Closed {
                v1,
                v2,
                v3,
                x,
                a1,
                a3,
                hh,
                roll,
            } => Euler321 {
                yaw_rad: v2.atan2(v1) - x.asin(),
                pitch_rad: a3.atan2(a1) - v3.atan2(hh),
                roll_rad: roll,
            },
        }
    }
}

/// The evaluation of the model at one (t, state, law).
#[derive(Debug, Clone, Copy)]
struct Eval {
    deriv: Deriv,
    altitude_m: f64,
    dh_m: f64,
    attitude: Attitude,
    throttle_pct: f64,
    alpha: f64,
    beta: f64,
    /// cos(alpha_t) = u / V (acos taken only when recording).
    cos_alpha_t: f64,
    mach: f64,
    q: f64,
    thrust_n: f64,
    airspeed: f64,
}

/// The terms of an evaluation that depend on time and position alone.
#[derive(Debug, Clone, Copy)]
struct PosTerms {
    /// Height above the ellipsoid \[m\].
    h: f64,
    /// h - h_lo \[m\].
    dh: f64,
    air: AirState,
    wind_eci: Vector<Eci>,
    omega_x_r: Vector<Eci>,
    /// F_base(h) \[N\].
    base_n: f64,
    gravity: Vector<Eci>,
}

/// The closed-form attitude of MODEL.md §5.3 for commanded alpha_c, beta_c
/// and roll phi, given the air-relative velocity resolved in L.
pub fn attitude_for_air_angles(
    v_air_l: &Vector<Launch>,
    alpha_c_rad: f64,
    beta_c_rad: f64,
    roll_rad: f64,
) -> Result<Euler321, FailureCause> {
    closed_form(
        v_air_l,
        alpha_c_rad,
        beta_c_rad,
        roll_rad,
        roll_rad.sin_cos().into(),
    )
    .map(|a| a.form.angles())
}

/// MODEL.md §5.3 carried out on (sin, cos) pairs: mathematically the same
/// angles as the atan2/asin form, without trigonometric calls.
#[inline]
fn closed_form(
    v_air_l: &Vector<Launch>,
    alpha_c: f64,
    beta_c: f64,
    roll: f64,
    roll_sc: [f64; 2],
) -> Result<Attitude, FailureCause> {
    let speed = v_air_l.norm();
    if speed == 0.0 {
        return Err(FailureCause::ZeroAirspeed);
    }
    let (v1, v2, v3) = (
        v_air_l.c(0) / speed,
        v_air_l.c(1) / speed,
        v_air_l.c(2) / speed,
    );
    let vb = if alpha_c == 0.0 && beta_c == 0.0 {
        [1.0, 0.0, 0.0]
    } else {
        let (sa, ca) = alpha_c.sin_cos();
        let (sb, cb) = beta_c.sin_cos();
        [ca * cb, sb, sa * cb]
    };
    let [sp, cp] = roll_sc;
    // A = R1(-phi) v_B.
    let a1 = vb[0];
    let a2 = cp * vb[1] - sp * vb[2];
    let a3 = sp * vb[1] + cp * vb[2];
    let rho = (v1 * v1 + v2 * v2).sqrt();
    if rho == 0.0 || a2.abs() > rho {
        return Err(FailureCause::AttitudeLaw {
            a2_abs: a2.abs(),
            rho,
        });
    }
    let (s_mu, c_mu) = (v2 / rho, v1 / rho);
    let x = a2 / rho;
    let c_d = (1.0 - x * x).max(0.0).sqrt();
    // psi = mu - asin(x)
    let s_psi = s_mu * c_d - c_mu * x;
    let c_psi = c_mu * c_d + s_mu * x;
    let hh = v1 * c_psi + v2 * s_psi;
    // theta = atan2(A3, A1) - atan2(v3, hh)
    let n1 = (a1 * a1 + a3 * a3).sqrt();
    let (s1, c1) = (a3 / n1, a1 / n1);
    let n2 = (hh * hh + v3 * v3).sqrt();
    let (s2, c2) = if n2 > 0.0 {
        (v3 / n2, hh / n2)
    } else {
        (0.0, 1.0)
    };
    Ok(Attitude {
        yaw: [s_psi, c_psi],
        pitch: [s1 * c2 - c1 * s2, c1 * c2 + s1 * s2],
        roll: roll_sc,
        form: AngleForm::Closed {
            v1,
            v2,
            v3,
            x,
            a1,
            a3,
            hh,
            roll,
        },
    })
}

impl<'a> Dynamics<'a> {
    /// The dynamics of one run: liftoff at `t_lo`, launch azimuth `psi_l`
    /// and pitch rate `thetadot` \[rad, rad/s\] (0 for table guidance).
    fn new(
        model: &'a Model,
        guidance: Guidance<'a>,
        t_lo: f64,
        psi_l: f64,
        thetadot: f64,
    ) -> Dynamics<'a> {
        let mission = &model.mission;
        Dynamics {
            model,
            guidance,
            after_engine_out: None,
            t_lo,
            h_lo: mission.site.height_m,
            eci_to_launch: model.eci_to_launch,
            psi_l,
            psi_l_sc: psi_l.sin_cos().into(),
            thetadot,
            roll: None,
            t1_abs: t_lo + mission.ramp_start_s,
            t2_abs: t_lo + mission.gravity_turn_start_s,
            throttle_hint: Cell::new(0),
            srb_hints: Default::default(),
            core_hints: Default::default(),
            hints: Default::default(),
            aero_hints: Default::default(),
            in_pitchover: Cell::new(false),
            grid: &[],
            grid_cursor: Cell::new(0),
        }
    }
}

impl Dynamics<'_> {
    /// The terms at time `t` under the roll program and law now set: from
    /// the shared rise's grid where it has t, computed otherwise. A step
    /// asks once for its midpoint and once for its end (which is the next
    /// step's start, handed on by [`Dynamics::rk4`]), so nothing is cached.
    #[inline]
    fn time_terms(&self, t: f64) -> TimeTerms {
        let key = t.to_bits();
        let mission = &self.model.mission;
        let g = self.grid_terms(key).unwrap_or_else(|| self.shared_terms(t));
        let (roll, roll_sc) = match self.roll {
            Some(r) => r.roll_from_decay(g.roll_decay),
            None => (
                mission.liftoff_roll_rad,
                mission.liftoff_roll_rad.sin_cos().into(),
            ),
        };
        // The pitchover pitch is only needed while pitchover is the law.
        let (pitch, pitch_sc) = match self.roll.filter(|_| self.in_pitchover.get()) {
            Some(r) => {
                let p = std::f64::consts::FRAC_PI_2 - self.thetadot * (t - r.t_po);
                (p, p.sin_cos().into())
            }
            None => (std::f64::consts::FRAC_PI_2, [1.0, 0.0]),
        };
        TimeTerms {
            t,
            earth: g.earth,
            roll,
            roll_sc,
            pitch,
            pitch_sc,
            srb_thrust_vac_n: g.srb_thrust_vac_n,
            srb_flow_kg_s: g.srb_flow_kg_s,
            throttle_pct: g.throttle_pct,
            core_thrust_vac_n: g.core_thrust_vac_n,
            core_flow_kg_s: g.core_flow_kg_s,
        }
    }

    /// The grid entry for the time with bits `key`, if the shared rise's
    /// grid has it within the next few entries (the cursor only moves
    /// forward; a time off the grid, e.g. inside a step split at an event,
    /// is computed instead).
    #[inline(always)]
    fn grid_terms(&self, key: u64) -> Option<GridTerms> {
        let c = self.grid_cursor.get();
        let end = self.grid.len().min(c + 4);
        for i in c..end {
            if self.grid[i].key == key {
                self.grid_cursor.set(i);
                return Some(self.grid[i]);
            }
        }
        None
    }

    /// The time terms that do not depend on the design point (see
    /// [`GridTerms`]).
    #[inline]
    fn shared_terms(&self, t: f64) -> GridTerms {
        let m = self.model;
        let (se, ce) = small_angle_sin_cos(OMEGA_E_RAD_S * (t - self.t_lo));
        let throttle = m
            .mission
            .throttle_schedule
            .eval_hinted(t, &self.throttle_hint)[0];
        let (srb_f, srb_mdot) = m.srb.thrust_and_flow(t, &self.srb_hints);
        let (core_f, core_mdot) = m.core.thrust_and_flow(throttle, &self.core_hints);
        GridTerms {
            key: t.to_bits(),
            earth: [se, ce],
            roll_decay: self.roll.map_or(f64::NAN, |r| r.decay(t)),
            srb_thrust_vac_n: srb_f,
            srb_flow_kg_s: srb_mdot,
            throttle_pct: throttle,
            core_thrust_vac_n: core_f,
            core_flow_kg_s: core_mdot,
        }
    }

    /// The model at (t, s) under `law`: [`Dynamics::position_terms`] then
    /// [`Dynamics::velocity_terms`].
    #[inline(always)]
    fn eval(&self, t: f64, s: &State, law: Law, engines: u32) -> Result<Eval, FailureCause> {
        let tt = self.time_terms(t);
        let pos = self.position_terms(&tt, &s.r)?;
        self.velocity_terms(&tt, &pos, s, law, engines)
    }

    /// The terms of an evaluation that depend on time and position alone:
    /// geodetic height, air, wind, base force, gravity, omega x r. Split
    /// from the rest so that a stage's position terms can be computed while
    /// the previous stage's velocity terms are (see [`Dynamics::rk4`]).
    #[inline(always)]
    fn position_terms(&self, tt: &TimeTerms, r: &Vector<Eci>) -> Result<PosTerms, FailureCause> {
        let m = self.model;
        let [se, ce] = tt.earth;
        // ECI -> ECEF is R3(+omega dt).
        let (x, y, z) = (r.c(0), r.c(1), r.c(2));
        let r_ecef = Vector::<Ecef>::new(ce * x + se * y, -se * x + ce * y, z);
        let geo = GeodeticTrig::from_ecef(&r_ecef);
        let h = geo.height_m;
        let dh = h - self.h_lo;
        let air = m.atmosphere.at_hinted(h, &self.hints[0])?;
        let [wn, we] = m.wind.at_hinted(h, dh, &self.hints[1])?;
        // Wind: N w_n + E w_e of the vehicle's NED (ECEF), rotated to ECI by R3(-omega dt).
        let w = geo.horizontal_in_ecef(wn, we);
        let (w0, w1, w2) = (w.c(0), w.c(1), w.c(2));
        let wind_eci = Vector::<Eci>::new(ce * w0 - se * w1, se * w0 + ce * w1, w2);
        let omega_x_r = Vector::<Eci>::new(-OMEGA_E_RAD_S * y, OMEGA_E_RAD_S * x, 0.0);
        Ok(PosTerms {
            h,
            dh,
            air,
            wind_eci,
            omega_x_r,
            base_n: m.aero.base_force_hinted(h, &self.aero_hints[1]),
            gravity: j2_gravity(r),
        })
    }

    /// The rest of an evaluation at (t, s) given its position terms.
    #[inline(always)]
    fn velocity_terms(
        &self,
        tt: &TimeTerms,
        pos: &PosTerms,
        s: &State,
        law: Law,
        engines: u32,
    ) -> Result<Eval, FailureCause> {
        let m = self.model;
        let (h, dh, air) = (pos.h, pos.dh, &pos.air);
        let v_air = s.v - pos.omega_x_r - pos.wind_eci;
        // Everything attitude-related is done in L: v_air_L once, then
        // C_BL v_air_L (rather than forming C_BI = C_BL C_LI).
        let v_air_l = self.eci_to_launch * v_air;

        let (attitude, throttle_pct, core_f, core_mdot) = self.command(tt, dh, law, &v_air_l)?;
        let c_bl = rotation_from_trig(attitude.yaw, attitude.pitch, attitude.roll);
        let v_air_b = c_bl * v_air_l;
        let (u, v, wb) = (v_air_b.c(0), v_air_b.c(1), v_air_b.c(2));
        let speed = (u * u + v * v + wb * wb).sqrt();
        let (alpha, beta, cos_alpha_t) = if speed == 0.0 {
            (0.0, 0.0, 1.0)
        } else {
            (
                wb.atan2(u),
                (v / speed).clamp(-1.0, 1.0).asin(),
                (u / speed).clamp(-1.0, 1.0),
            )
        };
        let q = 0.5 * air.density_kg_m3 * speed * speed;
        let mach = speed / air.speed_of_sound_m_s();

        let p = air.pressure_pa;
        let srb = &m.srb;
        let core = &m.core;
        let n_srb = srb.count as f64;
        let n_eng = engines as f64;
        let thrust = n_srb * (tt.srb_thrust_vac_n - p * srb.nozzle_exit_area_m2)
            + n_eng * (core_f - p * core.nozzle_exit_area_m2);
        let aero =
            m.aero
                .body_force_with_base(q, mach, alpha, beta, pos.base_n, &self.aero_hints[0]);
        let f_body = Vector::<Body>::new(thrust + aero[0], aero[1], aero[2]);
        let f_eci = self
            .eci_to_launch
            .inverse_apply(&c_bl.inverse_apply(&f_body));
        let v_dot = pos.gravity + f_eci * (1.0 / s.mass_kg);
        let m_dot = -(n_srb * tt.srb_flow_kg_s + n_eng * core_mdot);
        Ok(Eval {
            deriv: Deriv {
                r_dot: s.v,
                v_dot,
                m_dot,
            },
            altitude_m: h,
            dh_m: dh,
            attitude,
            throttle_pct,
            alpha,
            beta,
            cos_alpha_t,
            mach,
            q,
            thrust_n: thrust,
            airspeed: speed,
        })
    }

    /// One classical RK4 step of length `dt` from (t, s), given k1 = f(t, s):
    /// the sums of [`rk4_step`] (MODEL.md §5.4), evaluated in an order that
    /// shortens the chain of dependent operations. A stage's position is
    /// known one stage early (r_3 = r + h/2 v_2 needs only k_1), so its
    /// position terms are computed before the previous stage's velocity
    /// terms and the processor overlaps the two; the position terms of the
    /// state at the step's end (time `t_next`) come back with it, for the
    /// next k1. A failure is reported in the order [`rk4_step`] meets it.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn rk4(
        &self,
        t: f64,
        s: &State,
        k1: &Deriv,
        dt: f64,
        t_next: f64,
        law: Law,
        engines: u32,
    ) -> Result<(State, Result<PosTerms, FailureCause>, TimeTerms), FailureCause> {
        let half = 0.5 * dt;
        let tt_half = self.time_terms(t + half);
        let tt_full = self.time_terms(t + dt);
        let s2 = s.add_scaled(k1, half);
        let p2 = self.position_terms(&tt_half, &s2.r);
        // k2.r_dot = s2.v, so stage 3's position is known now.
        let r3 = s.r + s2.v * half;
        let p3 = self.position_terms(&tt_half, &r3);
        let k2 = self
            .velocity_terms(&tt_half, &p2?, &s2, law, engines)?
            .deriv;
        let s3 = State {
            r: r3,
            v: s.v + k2.v_dot * half,
            mass_kg: s.mass_kg + k2.m_dot * half,
        };
        let r4 = s.r + s3.v * dt;
        let p4 = self.position_terms(&tt_full, &r4);
        let k3 = self
            .velocity_terms(&tt_half, &p3?, &s3, law, engines)?
            .deriv;
        let s4 = State {
            r: r4,
            v: s.v + k3.v_dot * dt,
            mass_kg: s.mass_kg + k3.m_dot * dt,
        };
        let sixth = dt / 6.0;
        // k1.r_dot = s.v, k2.r_dot = s2.v, k3.r_dot = s3.v, k4.r_dot = s4.v.
        let r_new = s.r + (k1.r_dot + (s2.v + s3.v) * 2.0 + s4.v) * sixth;
        // t + dt is t_next but for rounding (a split step).
        let tt_next = if (t + dt).to_bits() == t_next.to_bits() {
            tt_full
        } else {
            self.time_terms(t_next)
        };
        let p_new = self.position_terms(&tt_next, &r_new);
        let k4 = self
            .velocity_terms(&tt_full, &p4?, &s4, law, engines)?
            .deriv;
        let new_state = State {
            r: r_new,
            v: s.v + (k1.v_dot + (k2.v_dot + k3.v_dot) * 2.0 + k4.v_dot) * sixth,
            mass_kg: s.mass_kg + (k1.m_dot + 2.0 * (k2.m_dot + k3.m_dot) + k4.m_dot) * sixth,
        };
        Ok((new_state, p_new, tt_next))
    }

    /// The evaluation at the end of a step from the time and position
    /// terms [`Dynamics::rk4`] returned with it.
    #[inline(always)]
    fn eval_after(
        &self,
        tt: &TimeTerms,
        pos: Result<PosTerms, FailureCause>,
        s: &State,
        law: Law,
        engines: u32,
    ) -> Result<Eval, FailureCause> {
        self.velocity_terms(tt, &pos?, s, law, engines)
    }

    /// The commanded attitude, throttle and per-engine core thrust and flow
    /// under `law`.
    #[inline]
    fn command(
        &self,
        tt: &TimeTerms,
        dh: f64,
        law: Law,
        v_air_l: &Vector<Launch>,
    ) -> Result<(Attitude, f64, f64, f64), FailureCause> {
        let mission = &self.model.mission;
        let sched = (tt.throttle_pct, tt.core_thrust_vac_n, tt.core_flow_kg_s);
        let t = tt.t;
        let att = match law {
            Law::VerticalRise => {
                let e = Euler321 {
                    yaw_rad: mission.liftoff_yaw_rad,
                    pitch_rad: std::f64::consts::FRAC_PI_2,
                    roll_rad: mission.liftoff_roll_rad,
                };
                Attitude {
                    yaw: e.yaw_rad.sin_cos().into(),
                    pitch: [1.0, 0.0],
                    roll: e.roll_rad.sin_cos().into(),
                    form: AngleForm::Known(e),
                }
            }
            Law::Pitchover => Attitude {
                yaw: self.psi_l_sc,
                pitch: tt.pitch_sc,
                roll: tt.roll_sc,
                form: AngleForm::Known(Euler321 {
                    yaw_rad: self.psi_l,
                    pitch_rad: tt.pitch,
                    roll_rad: tt.roll,
                }),
            },
            Law::Ramp { alpha1, beta1 } => {
                let w = (self.t2_abs - t) / (self.t2_abs - self.t1_abs);
                closed_form(v_air_l, alpha1 * w, beta1 * w, tt.roll, tt.roll_sc)?
            }
            Law::GravityTurn => closed_form(v_air_l, 0.0, 0.0, tt.roll, tt.roll_sc)?,
            Law::Table => match (self.after_engine_out.as_deref(), self.guidance) {
                (Some(g), _) | (None, Guidance::Table(g)) => {
                    let c = g.command(dh);
                    let e = c.attitude;
                    let core = &self.model.core;
                    return Ok((
                        Attitude {
                            yaw: e.yaw_rad.sin_cos().into(),
                            pitch: e.pitch_rad.sin_cos().into(),
                            roll: e.roll_rad.sin_cos().into(),
                            form: AngleForm::Known(e),
                        },
                        c.throttle_pct,
                        core.thrust_vac_n(c.throttle_pct),
                        core.mass_flow_kg_s(c.throttle_pct),
                    ));
                }
                (None, Guidance::Phases { .. }) => return Err(FailureCause::NoTable),
            },
        };
        Ok((att, sched.0, sched.1, sched.2))
    }
}

fn sample_of(
    ev: &Eval,
    t: f64,
    t_lo: f64,
    s: &State,
    event: Option<Event>,
    whole_second: bool,
) -> Sample {
    Sample {
        time_s: t,
        time_since_liftoff_s: t - t_lo,
        event,
        whole_second,
        altitude_m: ev.altitude_m,
        delta_altitude_m: ev.dh_m,
        attitude: ev.attitude.form.angles(),
        throttle_pct: ev.throttle_pct,
        alpha_rad: ev.alpha,
        beta_rad: ev.beta,
        alpha_total_rad: ev.cos_alpha_t.acos(),
        mach: ev.mach,
        dynamic_pressure_pa: ev.q,
        mass_kg: s.mass_kg,
        thrust_n: ev.thrust_n,
        airspeed_m_s: ev.airspeed,
    }
}

/// Snap tolerance for events at grid times (MODEL.md §5.4).
const EVENT_SNAP_S: f64 = 1e-9;

/// Run one simulation from SRB ignition to SRB separation (or, with
/// [`RunOptions::resume`], from a checkpoint to SRB separation; the
/// recorder then sees the boundaries after the checkpoint).
///
/// Case errors (the input alone) come back as [`SimError::Case`]; run
/// failures (this trial point) as [`SimError::Run`] with time and cause.
pub fn simulate<R: Recorder>(
    model: &Model,
    guidance: Guidance<'_>,
    options: &RunOptions<'_>,
    recorder: &mut R,
) -> Result<RunOutput, SimError> {
    match run(model, guidance, options, recorder, Stop::AtSeparation)? {
        Flown::Whole(out) => Ok(out),
        Flown::Rise(_) | Flown::NoRise => {
            Err(CaseError::invalid("run", "a whole flight stopped at pitchover (a bug)").into())
        }
    }
}

/// [`simulate`], or with [`Stop::AtPitchover`] the vertical rise alone.
fn run<R: Recorder>(
    model: &Model,
    guidance: Guidance<'_>,
    options: &RunOptions<'_>,
    recorder: &mut R,
    stop: Stop,
) -> Result<Flown, SimError> {
    let mission = &model.mission;
    let table_guidance = matches!(guidance, Guidance::Table(_));
    if let Some(rise) = options.vertical_rise {
        if table_guidance
            || options.resume.is_some()
            || options.engine_out_since_liftoff_s.is_some()
            || stop == Stop::AtPitchover
        {
            return Err(CaseError::invalid(
                "vertical_rise",
                "a shared vertical rise is for phase guidance from liftoff with no engine out",
            )
            .into());
        }
        if rise.liftoff
            != (
                model.liftoff.time_s.to_bits(),
                model.liftoff.mass_kg.to_bits(),
            )
        {
            return Err(CaseError::invalid(
                "vertical_rise",
                "the vertical rise is another model's",
            )
            .into());
        }
    }
    if options.resume.is_some() && !table_guidance {
        return Err(CaseError::invalid(
            "resume",
            "only a table flight can be continued from a checkpoint",
        )
        .into());
    }
    if options.resume.is_some() && options.engine_out_since_liftoff_s.is_some() {
        return Err(CaseError::invalid(
            "engine_out_s",
            "a run continued from a checkpoint has had its engine out already",
        )
        .into());
    }
    if options.engine_out_guidance.is_some()
        && !(table_guidance && options.engine_out_since_liftoff_s.is_some())
    {
        return Err(CaseError::invalid(
            "engine_out_s",
            "a table after the engine out needs table guidance and an engine-out time",
        )
        .into());
    }
    // Liftoff and separation: with table guidance the pre-liftoff throttle
    // is the table's first row, so they are recomputed (a resumed run has
    // lifted off already and keeps its checkpoint's).
    let (t_lo, liftoff_mass_kg, t_sep) = match (options.resume, guidance) {
        (Some(cp), _) => (cp.liftoff_time_s, cp.state.mass_kg, cp.separation_time_s),
        (
            None,
            Guidance::Phases {
                launch_azimuth_deg,
                pitch_rate_deg_s,
            },
        ) => {
            if !launch_azimuth_deg.is_finite() || !pitch_rate_deg_s.is_finite() {
                return Err(CaseError::invalid(
                    "design point",
                    "launch azimuth and pitch rate must be finite",
                )
                .into());
            }
            (
                model.liftoff.time_s,
                model.liftoff.mass_kg,
                model.separation_time_s,
            )
        }
        (None, Guidance::Table(g)) => {
            let pad = Pad::new(
                &model.srb,
                &model.core,
                PreLiftoffThrottle::Constant(g.initial_throttle_pct()),
                model.pad_pressure_pa,
                model.ignition_mass_kg,
            );
            let lo = pad.liftoff()?;
            let sep = model.srb.separation_time_s(lo.time_s)?;
            (lo.time_s, lo.mass_kg, sep)
        }
    };
    let mut engines = options.resume.map_or(model.core.count, |cp| cp.engines);
    let t_eo = match options.engine_out_since_liftoff_s {
        Some(x) => {
            if model.core.count < 2 {
                return Err(CaseError::invalid(
                    "engine_out_s",
                    "an engine out needs at least two core engines",
                )
                .into());
            }
            if !(x.is_finite() && x > 0.0 && t_lo + x < t_sep) {
                return Err(CaseError::invalid(
                    "engine_out_s",
                    format!(
                        "must lie after liftoff and before SRB separation (0, {:.3}) s",
                        t_sep - t_lo
                    ),
                )
                .into());
            }
            Some(t_lo + x)
        }
        None => None,
    };

    let (psi_l, thetadot) = match guidance {
        Guidance::Phases {
            launch_azimuth_deg,
            pitch_rate_deg_s,
        } => (
            launch_azimuth_deg.to_radians(),
            pitch_rate_deg_s.to_radians(),
        ),
        Guidance::Table(_) => (0.0, 0.0),
    };
    let mut dynamics = Dynamics::new(model, guidance, t_lo, psi_l, thetadot);

    // Time events after liftoff, in order.
    let mut time_events: Vec<(f64, Event)> = Vec::with_capacity(4);
    if !table_guidance {
        time_events.push((dynamics.t1_abs, Event::RampStart));
        time_events.push((dynamics.t2_abs, Event::GravityTurnStart));
    }
    if let Some(t) = t_eo {
        time_events.push((t, Event::EngineOut));
    }
    time_events.push((t_sep, Event::SrbSeparation));
    time_events.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut next_event = 0usize;

    let r0: Vector<Eci> = model.site_ecef.retag();
    let mut state = State {
        r: r0,
        v: Vector::new(-OMEGA_E_RAD_S * r0.c(1), OMEGA_E_RAD_S * r0.c(0), 0.0),
        mass_kg: liftoff_mass_kg,
    };
    let h = mission.step_s;
    let per_s = mission.steps_per_s as u64;
    let mut k: u64 = 0;
    let mut t = t_lo;
    let mut engine_out_checkpoint = None;
    let fail = |t: f64, cause: FailureCause| SimError::Run(RunFailure { time_s: t, cause });

    let mut law = match guidance {
        Guidance::Table(_) => Law::Table,
        Guidance::Phases { .. } => Law::VerticalRise,
    };
    let mut events: Vec<EventTime> = Vec::with_capacity(6);
    let mut n_eval: u64 = 0;
    if let Some(cp) = options.resume {
        state = cp.state;
        t = cp.time_s;
        k = cp.grid_index;
        events.clone_from(&cp.events);
        next_event = time_events.partition_point(|&(te, _)| te <= t + EVENT_SNAP_S);
    }
    let tower = mission.tower_clear_height_m;
    let start_pitchover = |dynamics: &mut Dynamics, t_po: f64| {
        let psi0 = mission.liftoff_yaw_rad;
        let phi_s = mission.liftoff_roll_rad + (psi_l - psi0);
        let d = wrap180_deg((mission.roll_command_rad - phi_s).to_degrees()).to_radians();
        dynamics.roll = Some(RollProgram::new(
            t_po,
            phi_s,
            d,
            mission.roll_time_constant_s,
        ));
        dynamics.in_pitchover.set(true);
    };

    if stop == Stop::AtPitchover && tower <= 0.0 {
        return Ok(Flown::NoRise);
    }
    let mut ev;
    if let Some(rise) = options.vertical_rise {
        // The rise's samples as this run's recorder would have had them.
        let every = recorder.every_step();
        for sample in &rise.samples {
            if every || sample.whole_second || sample.event.is_some() {
                recorder.record(sample);
            }
        }
        state = rise.state;
        t = rise.pitchover_time_s;
        k = rise.grid_index;
        events.clone_from(&rise.events);
        n_eval = rise.derivative_evaluations;
        dynamics.grid = &rise.grid;
        start_pitchover(&mut dynamics, t);
        law = Law::Pitchover;
        ev = dynamics
            .eval(t, &state, law, engines)
            .map_err(|c| fail(t, c))?;
        n_eval += 1;
        mark_event(
            &mut events,
            recorder,
            &ev,
            t,
            t_lo,
            &state,
            Event::PitchoverStart,
        );
    } else {
        // Liftoff boundary (or the checkpoint's, already recorded by its run).
        ev = dynamics
            .eval(t, &state, law, engines)
            .map_err(|c| fail(t, c))?;
        n_eval += 1;
        if options.resume.is_none() {
            // dh at liftoff is 0 by definition (MODEL.md §5.4).
            ev.dh_m = 0.0;
            mark_event(&mut events, recorder, &ev, t, t_lo, &state, Event::Liftoff);
        }
        if options.resume.is_none() && matches!(law, Law::VerticalRise) && tower <= 0.0 {
            start_pitchover(&mut dynamics, t);
            law = Law::Pitchover;
            ev = dynamics
                .eval(t, &state, law, engines)
                .map_err(|c| fail(t, c))?;
            n_eval += 1;
            ev.dh_m = 0.0;
            mark_event(
                &mut events,
                recorder,
                &ev,
                t,
                t_lo,
                &state,
                Event::PitchoverStart,
            );
        }
        if options.resume.is_none() {
            recorder.record(&sample_of(&ev, t, t_lo, &state, None, true));
        }
    }

    loop {
        // The next boundary: the grid time, or an earlier event.
        let t_grid = t_lo + (k + 1) as f64 * h;
        let (mut t_end, mut on_grid) = (t_grid, true);
        if let Some(&(te, _)) = time_events.get(next_event) {
            if te < t_grid - EVENT_SNAP_S {
                t_end = te;
                on_grid = false;
            }
        }
        let dt = t_end - t;
        n_eval += 3;
        let (mut new_state, pos_new, tt_new) = dynamics
            .rk4(t, &state, &ev.deriv, dt, t_end, law, engines)
            .map_err(|c| fail(t, c))?;
        let mut t_new = t_end;
        check_state(&new_state).map_err(|c| fail(t_new, c))?;
        let mut ev_new = dynamics
            .eval_after(&tt_new, pos_new, &new_state, law, engines)
            .map_err(|c| fail(t_new, c))?;
        n_eval += 1;

        // Tower clear: a state event inside the step.
        if matches!(law, Law::VerticalRise) && ev_new.dh_m >= tower {
            let (mut lo, mut hi) = (0.0, dt);
            let mut hi_state = new_state;
            while hi - lo > EVENT_SNAP_S {
                let mid = 0.5 * (lo + hi);
                n_eval += 3;
                let (s_mid, pos_mid, tt_mid) = dynamics
                    .rk4(t, &state, &ev.deriv, mid, t + mid, law, engines)
                    .map_err(|c| fail(t + mid, c))?;
                check_state(&s_mid).map_err(|c| fail(t + mid, c))?;
                let probe = dynamics
                    .eval_after(&tt_mid, pos_mid, &s_mid, law, engines)
                    .map_err(|c| fail(t + mid, c))?;
                n_eval += 1;
                if probe.dh_m >= tower {
                    hi = mid;
                    hi_state = s_mid;
                } else {
                    lo = mid;
                }
            }
            let snapped = dt - hi <= EVENT_SNAP_S;
            let t_po = if snapped { t_end } else { t + hi };
            let s_po = if snapped { new_state } else { hi_state };
            if stop == Stop::AtPitchover {
                if snapped || next_event != 0 {
                    return Ok(Flown::NoRise);
                }
                return Ok(Flown::Rise(VerticalRise {
                    liftoff: (
                        model.liftoff.time_s.to_bits(),
                        model.liftoff.mass_kg.to_bits(),
                    ),
                    pitchover_time_s: t_po,
                    state: s_po,
                    grid_index: k,
                    derivative_evaluations: n_eval,
                    events,
                    samples: Vec::new(),
                    grid: Vec::new(),
                }));
            }
            start_pitchover(&mut dynamics, t_po);
            law = Law::Pitchover;
            let ev_po = dynamics
                .eval(t_po, &s_po, law, engines)
                .map_err(|c| fail(t_po, c))?;
            n_eval += 1;
            mark_event(
                &mut events,
                recorder,
                &ev_po,
                t_po,
                t_lo,
                &s_po,
                Event::PitchoverStart,
            );
            if !snapped {
                // Fly the rest of this step in pitchover.
                state = s_po;
                t = t_po;
                ev = ev_po;
                continue;
            }
            new_state = s_po;
            t_new = t_po;
            ev_new = ev_po;
        } else if ev_new.dh_m < 0.0 {
            return Err(fail(
                t_new,
                FailureCause::BelowLaunchHeight { dh_m: ev_new.dh_m },
            ));
        }
        if on_grid {
            k += 1;
        }
        state = new_state;
        t = t_new;
        ev = ev_new;

        // Time events firing at this boundary.
        let mut finished = false;
        while let Some(&(te, event)) = time_events.get(next_event) {
            if te > t + EVENT_SNAP_S {
                break;
            }
            next_event += 1;
            match event {
                Event::RampStart => {
                    let po_started = matches!(law, Law::Pitchover);
                    let t_po = dynamics.roll.map(|r| r.t_po).unwrap_or(t);
                    if !po_started || t_po >= t {
                        return Err(fail(
                            t,
                            FailureCause::RampBeforePitchover {
                                ramp_start_s: mission.ramp_start_s,
                                pitchover_start_s: t_po - t_lo,
                            },
                        ));
                    }
                    // alpha_1, beta_1 from this state under the pitchover attitude.
                    law = Law::Ramp {
                        alpha1: ev.alpha,
                        beta1: ev.beta,
                    };
                    dynamics.t1_abs = t;
                    dynamics.in_pitchover.set(false);
                }
                Event::GravityTurnStart => {
                    law = Law::GravityTurn;
                    dynamics.t2_abs = t;
                }
                Event::EngineOut => {
                    engines -= 1;
                    // The flight software's table from here on, built from
                    // where the vehicle is now (MODEL.md §9).
                    if let Some(g) = options.engine_out_guidance {
                        dynamics.after_engine_out = Some(g.after_engine_out(ev.dh_m)?);
                    }
                }
                Event::SrbSeparation => finished = true,
                Event::Liftoff | Event::PitchoverStart => {}
            }
            if !finished {
                ev = dynamics
                    .eval(t, &state, law, engines)
                    .map_err(|c| fail(t, c))?;
                n_eval += 1;
            }
            mark_event(&mut events, recorder, &ev, t, t_lo, &state, event);
            if event == Event::EngineOut && table_guidance {
                engine_out_checkpoint = Some(Checkpoint {
                    time_s: t,
                    state,
                    engines,
                    grid_index: k,
                    liftoff_time_s: t_lo,
                    separation_time_s: t_sep,
                    events: events.clone(),
                });
            }
        }
        let whole_second = on_grid && k % per_s == 0;
        if whole_second || recorder.every_step() {
            recorder.record(&sample_of(&ev, t, t_lo, &state, None, whole_second));
        }
        if finished {
            break;
        }
    }

    if stop == Stop::AtPitchover {
        return Ok(Flown::NoRise);
    }
    let separation = separation_state(&dynamics, t, &state, &ev);
    Ok(Flown::Whole(RunOutput {
        events,
        separation,
        derivative_evaluations: n_eval,
        engine_out_checkpoint,
    }))
}

/// Step-end failure tests of MODEL.md §5.4 that need no model evaluation
/// (non-finite state, mass exhausted); dh < 0 is tested on the evaluation.
fn check_state(s: &State) -> Result<(), FailureCause> {
    if !s.is_finite() {
        return Err(FailureCause::NonFinite);
    }
    if s.mass_kg <= 0.0 {
        return Err(FailureCause::MassExhausted);
    }
    Ok(())
}

fn separation_state(dynamics: &Dynamics, t: f64, s: &State, ev: &Eval) -> SeparationState {
    let e2i = ecef_to_eci(t - dynamics.t_lo);
    let geo = Geodetic::from_ecef(&e2i.inverse_apply(&s.r));
    let omega_x_r = Vector::<Eci>::new(-OMEGA_E_RAD_S * s.r.c(1), OMEGA_E_RAD_S * s.r.c(0), 0.0);
    let v_rel_eci = s.v - omega_x_r;
    let v_rel_ecef = e2i.inverse_apply(&v_rel_eci);
    let v_ned = geo.ecef_to_ned() * v_rel_ecef;
    let (vn, ve, vd) = (v_ned.c(0), v_ned.c(1), v_ned.c(2));
    let speed = v_rel_eci.norm();
    let dh = geo.height_m - dynamics.h_lo;
    SeparationState {
        time_since_liftoff_s: t - dynamics.t_lo,
        time_since_ignition_s: t,
        altitude_rate_m_s: -vd,
        heading_deg: wrap360_deg(ve.atan2(vn).to_degrees()),
        altitude_m: geo.height_m,
        delta_altitude_m: dh,
        delta_altitude_ft: dh / M_PER_FT,
        earth_relative_speed_m_s: speed,
        inertial_speed_m_s: s.v.norm(),
        flight_path_angle_deg: (-vd).atan2(vn.hypot(ve)).to_degrees(),
        mach: ev.mach,
        dynamic_pressure_pa: ev.q,
        mass_kg: s.mass_kg,
        latitude_deg: geo.latitude_rad.to_degrees(),
        longitude_deg: geo.longitude_rad.to_degrees(),
    }
}

/// An event fires at a boundary: its time goes into the run's event list
/// and its sample (under the law that starts there) to the recorder.
fn mark_event<R: Recorder>(
    events: &mut Vec<EventTime>,
    recorder: &mut R,
    ev: &Eval,
    t: f64,
    t_lo: f64,
    s: &State,
    event: Event,
) {
    events.push(EventTime {
        event,
        time_s: t,
        time_since_liftoff_s: t - t_lo,
        delta_altitude_m: ev.dh_m,
    });
    recorder.record(&sample_of(ev, t, t_lo, s, Some(event), false));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constants::MU_M3_S2;
    use crate::geometry::gravity::gravity_with_j2;
    use approx::assert_relative_eq;

    /// A vacuum, no-thrust ballistic arc with J2 off, integrated by the
    /// simulation's RK4 at its default step: the two-body specific energy
    /// and angular momentum are invariants. Start at 50 km altitude with
    /// 2 km/s at 40 deg flight path (a boost-stage-like arc) for 240 s.
    /// RK4's local error is O(h^5); at h = 0.02 s the drift over 12 000
    /// steps is ~1e-13 relative, so 1e-11 is a tolerance that would catch a
    /// wrong stage weight (first-order error ~1e-5) or a gravity sign slip.
    #[test]
    fn ballistic_arc_conserves_two_body_invariants() {
        let r0 = 6_378_137.0 + 50_000.0;
        let (sg, cg) = 40f64.to_radians().sin_cos();
        let mut s = State {
            r: Vector::new(r0, 0.0, 0.0),
            v: Vector::new(2000.0 * sg, 2000.0 * cg, 0.0),
            mass_kg: 1000.0,
        };
        let f = |_t: f64, s: &State| -> Result<Deriv, ()> {
            Ok(Deriv {
                r_dot: s.v,
                v_dot: gravity_with_j2(&s.r, 0.0),
                m_dot: 0.0,
            })
        };
        let energy = |s: &State| 0.5 * s.v.dot(&s.v) - MU_M3_S2 / s.r.norm();
        let momentum = |s: &State| s.r.cross(&s.v);
        let (e0, h0) = (energy(&s), momentum(&s));
        let h = 0.02;
        for k in 0..12_000u32 {
            let t = k as f64 * h;
            let k1 = f(t, &s).unwrap();
            s = rk4_step(t, &s, &k1, h, f).unwrap();
        }
        assert!(
            s.r.norm() > 6_378_137.0 + 40_000.0,
            "still well above ground"
        );
        assert!(
            s.r.norm() < 6_378_137.0 + 100_000.0,
            "and past its apogee: a real arc was flown"
        );
        assert_relative_eq!(energy(&s), e0, max_relative = 1e-11);
        let h1 = momentum(&s);
        assert_relative_eq!(h1.norm(), h0.norm(), max_relative = 1e-11);
        assert!(
            (h1 - h0).norm() / h0.norm() < 1e-11,
            "the orbit plane is fixed"
        );
    }

    /// The simulation's RK4 ([`Dynamics::rk4`], which computes each
    /// stage's position terms early) gives the sums of the reference
    /// [`rk4_step`] to the bit, and so does the end-of-step evaluation from
    /// the position terms it hands back: 150 steps of 0.02 s under each law
    /// that integrates after liftoff, from a climbing state over the
    /// reference pad (January mean wind), every state and derivative
    /// compared bit for bit.
    /// A run started from the shared vertical rise is the run from liftoff
    /// to the bit: the same output (events, separation state, evaluation
    /// count) and the same samples, for a recorder of every step and one of
    /// events and whole seconds, at points across the design bounds and on
    /// a month whose rise differs (July). Debug text of f64 is the shortest
    /// round trip, so equal text is equal bits.
    #[test]
    fn a_run_from_the_shared_vertical_rise_is_the_run_from_liftoff() {
        use crate::reference::MissionData;
        for month in [1, 7] {
            let case = MissionData::reference()
                .case_for_month(month, None)
                .unwrap();
            let model = Model::from_case(&case).unwrap();
            let rise = VerticalRise::fly(&model).expect("the reference mission has a tower");
            assert!(rise.pitchover_time_s() > model.liftoff.time_s + 1.0);
            for (az, rate) in [(90.0, 0.42), (80.5, 0.3), (101.25, 0.61), (87.587, 0.4695)] {
                let guidance = Guidance::Phases {
                    launch_azimuth_deg: az,
                    pitch_rate_deg_s: rate,
                };
                for every_step in [true, false] {
                    let fly = |shared: Option<&VerticalRise>| {
                        let mut rec = Trajectory {
                            every_step,
                            samples: Vec::new(),
                        };
                        let options = RunOptions {
                            vertical_rise: shared,
                            ..RunOptions::default()
                        };
                        let out = simulate(&model, guidance, &options, &mut rec);
                        format!("{out:?} {:?}", rec.samples)
                    };
                    assert_eq!(
                        fly(Some(&rise)),
                        fly(None),
                        "month {month} at ({az}, {rate})"
                    );
                }
            }
            // Another model's rise is refused, not flown.
            let other = MissionData::reference()
                .case_for_month(if month == 1 { 7 } else { 1 }, None)
                .unwrap();
            let other = Model::from_case(&other).unwrap();
            let options = RunOptions {
                vertical_rise: Some(&rise),
                ..RunOptions::default()
            };
            let g = Guidance::Phases {
                launch_azimuth_deg: 90.0,
                pitch_rate_deg_s: 0.42,
            };
            assert_ne!(
                (
                    other.liftoff.time_s.to_bits(),
                    other.liftoff.mass_kg.to_bits()
                ),
                (
                    model.liftoff.time_s.to_bits(),
                    model.liftoff.mass_kg.to_bits()
                ),
                "January and July lift off differently"
            );
            assert!(matches!(
                simulate(&other, g, &options, &mut NoRecorder),
                Err(SimError::Case(_))
            ));
        }
    }

    /// The rise's time grid is what a run from it reads: it covers every
    /// step from pitchover to separation (two entries a step), and a grid
    /// with its SRB thrust changed flies differently, so the equality of
    /// the test above is that of the grid's terms with the computed ones,
    /// not of two computations.
    #[test]
    fn a_run_from_the_rise_reads_its_time_grid() {
        use crate::reference::MissionData;
        let case = MissionData::reference().case_for_month(1, None).unwrap();
        let model = Model::from_case(&case).unwrap();
        let rise = VerticalRise::fly(&model).unwrap();
        let h = model.mission.step_s;
        let steps = (model.separation_time_s - rise.pitchover_time_s) / h;
        let n = rise.grid.len() as f64;
        assert!(
            (n - 2.0 * steps).abs() <= 3.0,
            "{n} entries for {steps} steps"
        );
        let g = case.mission.initial_guess;
        let guidance = Guidance::Phases {
            launch_azimuth_deg: g.launch_azimuth_deg,
            pitch_rate_deg_s: g.pitch_rate_deg_s,
        };
        let fly = |rise: &VerticalRise| {
            let options = RunOptions {
                vertical_rise: Some(rise),
                ..RunOptions::default()
            };
            simulate(&model, guidance, &options, &mut NoRecorder).unwrap()
        };
        let mut tampered = rise.clone();
        for e in &mut tampered.grid {
            e.srb_thrust_vac_n *= 1.01;
        }
        let (a, b) = (fly(&rise), fly(&tampered));
        // 1 % more SRB thrust for two minutes climbs visibly faster.
        assert!(
            b.separation.altitude_m > a.separation.altitude_m + 100.0,
            "{} vs {}",
            b.separation.altitude_m,
            a.separation.altitude_m
        );
    }

    #[test]
    fn pipelined_rk4_is_the_reference_rk4_to_the_bit() {
        use crate::reference::MissionData;
        let case = MissionData::reference().case_for_month(1, None).unwrap();
        let model = Model::from_case(&case).unwrap();
        let g = case.mission.initial_guess;
        let guidance = Guidance::Phases {
            launch_azimuth_deg: g.launch_azimuth_deg,
            pitch_rate_deg_s: g.pitch_rate_deg_s,
        };
        let t_lo = model.liftoff.time_s;
        let (psi_l, thetadot) = (
            g.launch_azimuth_deg.to_radians(),
            g.pitch_rate_deg_s.to_radians(),
        );
        let engines = model.core.count;
        let bits = |s: &State| {
            let mut b = [0u64; 7];
            for i in 0..3 {
                b[i] = s.r.c(i).to_bits();
                b[3 + i] = s.v.c(i).to_bits();
            }
            b[6] = s.mass_kg.to_bits();
            b
        };
        let dbits = |d: &Deriv| {
            let mut b = [0u64; 7];
            for i in 0..3 {
                b[i] = d.r_dot.c(i).to_bits();
                b[3 + i] = d.v_dot.c(i).to_bits();
            }
            b[6] = d.m_dot.to_bits();
            b
        };
        for law in [
            Law::VerticalRise,
            Law::Pitchover,
            Law::Ramp {
                alpha1: 0.02,
                beta1: -0.01,
            },
            Law::GravityTurn,
        ] {
            let mut d = Dynamics::new(&model, guidance, t_lo, psi_l, thetadot);
            if !matches!(law, Law::VerticalRise) {
                d.roll = Some(RollProgram::new(t_lo + 4.0, 0.3, 1.2, 4.0));
                d.in_pitchover.set(matches!(law, Law::Pitchover));
            }
            let r: Vector<Eci> = model.site_ecef.retag();
            let l = &model.eci_to_launch;
            let omega_x_r =
                Vector::<Eci>::new(-OMEGA_E_RAD_S * r.c(1), OMEGA_E_RAD_S * r.c(0), 0.0);
            let mut s = State {
                r: r - l.row(2) * 300.0,
                v: omega_x_r - l.row(2) * 120.0 + l.row(0) * 25.0 + l.row(1) * 6.0,
                mass_kg: model.liftoff.mass_kg,
            };
            let h = 0.02;
            let t0 = t_lo + 4.0;
            let mut k1 = d.eval(t0, &s, law, engines).unwrap().deriv;
            for k in 0..150u32 {
                let t = t0 + k as f64 * h;
                let t_next = t0 + (k + 1) as f64 * h;
                let want = rk4_step(t, &s, &k1, t_next - t, |t, s| {
                    d.eval(t, s, law, engines).map(|e| e.deriv)
                })
                .unwrap();
                let (got, pos, tt) = d.rk4(t, &s, &k1, t_next - t, t_next, law, engines).unwrap();
                assert_eq!(bits(&got), bits(&want), "{law:?} step {k}");
                let end = d.eval(t_next, &want, law, engines).unwrap().deriv;
                let end_got = d.eval_after(&tt, pos, &got, law, engines).unwrap().deriv;
                assert_eq!(dbits(&end_got), dbits(&end), "{law:?} step {k} end");
                s = got;
                k1 = end_got;
            }
            assert!(s.r.norm() > r.norm() + 500.0, "{law:?}: it climbed");
        }
    }

    /// The small-angle series agrees with libm to an ulp or two over the
    /// whole range where it is used (and libm takes over beyond).
    #[test]
    fn small_angle_sin_cos_matches_libm() {
        for i in -400..=400 {
            let x = i as f64 * 0.0000625;
            let (s, c) = small_angle_sin_cos(x);
            assert!(
                (s - x.sin()).abs() <= 4.0 * f64::EPSILON * x.abs().max(1e-300),
                "sin {x}"
            );
            assert!((c - x.cos()).abs() <= 2.0 * f64::EPSILON, "cos {x}");
        }
        assert_eq!(small_angle_sin_cos(0.5), 0.5f64.sin_cos());
    }

    /// The roll program's sin/cos shortcut agrees with libm's sin/cos of the
    /// same roll angle to a few ulps, on both sides of the switch.
    #[test]
    fn roll_program_sin_cos_matches_libm() {
        let r = RollProgram::new(7.3, 1.6, 1.4, 4.0);
        for i in 0..2000 {
            let t = 7.3 + i as f64 * 0.06;
            let (phi, [s, c]) = r.roll_sin_cos(t);
            assert!((phi - (1.6 + 1.4 * (1.0 - (-(t - 7.3) / 4.0f64).exp()))).abs() < 1e-15);
            assert!(
                (s - phi.sin()).abs() < 1e-15 && (c - phi.cos()).abs() < 1e-15,
                "t {t}"
            );
        }
    }

    /// RK4 integrates a cubic in t exactly (its error term is the fifth
    /// derivative): x' = 3 t^2 from 0 to 1 in one step gives 1.
    #[test]
    fn rk4_is_exact_for_a_cubic() {
        let s = State {
            r: Vector::new(0.0, 0.0, 0.0),
            v: Vector::new(0.0, 0.0, 0.0),
            mass_kg: 0.0,
        };
        let f = |t: f64, _s: &State| -> Result<Deriv, ()> {
            Ok(Deriv {
                r_dot: Vector::new(3.0 * t * t, 0.0, 0.0),
                v_dot: Vector::new(0.0, 0.0, 0.0),
                m_dot: 5.0 * t * t * t * t,
            })
        };
        let k1 = f(0.0, &s).unwrap();
        let e = rk4_step(0.0, &s, &k1, 1.0, f).unwrap();
        assert_relative_eq!(e.r.c(0), 1.0, max_relative = 1e-15);
        // For a pure quadrature RK4 is Simpson's rule (weights 1-4-1): on
        // 5 t^4 it gives (0 + 4 * 5/16 + 5)/6 = 25/24, not the exact 1.
        assert_relative_eq!(e.mass_kg, 25.0 / 24.0, max_relative = 1e-15);
    }

    /// The closed-form attitude at alpha = beta = 0 points body x along the
    /// air-relative velocity; at non-zero angles the body-axis air velocity
    /// has exactly the commanded alpha and beta (checked by rotating back).
    #[test]
    fn closed_form_attitude_reproduces_the_commanded_angles() {
        let v = Vector::<Launch>::new(120.0, -35.0, -400.0);
        for (a, b, phi) in [(0.0, 0.0, 0.3), (0.02, -0.01, 2.9), (-0.03, 0.015, -1.2)] {
            let e = attitude_for_air_angles(&v, a, b, phi).unwrap();
            let vb = e.to_rotation() * v;
            let speed = v.norm();
            let alpha = vb.c(2).atan2(vb.c(0));
            let beta = (vb.c(1) / speed).asin();
            assert!((alpha - a).abs() < 1e-12, "alpha {alpha} vs {a}");
            assert!((beta - b).abs() < 1e-12, "beta {beta} vs {b}");
            assert!((e.roll_rad - phi).abs() < 1e-15);
        }
        // A vertical air-relative velocity has no solution (rho = 0).
        let up = Vector::<Launch>::new(0.0, 0.0, -100.0);
        assert!(matches!(
            attitude_for_air_angles(&up, 0.0, 0.0, 0.0),
            Err(FailureCause::AttitudeLaw { .. })
        ));
        // The trig-only path gives the same matrix as the angle path.
        let att = closed_form(&v, 0.02, -0.01, 2.9, 2.9f64.sin_cos().into()).unwrap();
        let m1 = rotation_from_trig(att.yaw, att.pitch, att.roll);
        let m2 = att.form.angles().to_rotation();
        for i in 0..3 {
            for j in 0..3 {
                assert!((m1.at(i, j) - m2.at(i, j)).abs() < 1e-14);
            }
        }
    }
}
