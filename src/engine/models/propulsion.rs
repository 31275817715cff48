//! SRB and core propulsion, pre-liftoff mass, liftoff and separation times
//! (MODEL.md §4, §5.1, §5.4).

use crate::constants::G0_M_S2;
use crate::error::CaseError;
use std::cell::Cell;

use crate::table::{Table, Table1D};

/// Solid rocket boosters at the day's PMBT.
#[derive(Debug, Clone, PartialEq)]
pub struct Srb {
    /// Number of boosters n_srb.
    pub count: u32,
    /// Nozzle exit area per booster \[m^2\].
    pub nozzle_exit_area_m2: f64,
    /// Per-booster vacuum separation thrust \[N\].
    pub separation_thrust_n: f64,
    /// Burn-rate factor k = exp(s (T - T_ref)).
    pub burn_rate_factor: f64,
    thrust_ref: Table1D,
    flow_ref: Table1D,
    /// Thrust and flow on one axis when the two tables share it (one lookup).
    fused: Option<Table<2>>,
}

/// Two single-column tables on the same axis as one two-column table.
fn fuse(a: &Table1D, b: &Table1D) -> Option<Table<2>> {
    if a.axis() != b.axis() {
        return None;
    }
    Table::new(a.axis(), [&a.values(), &b.values()], "x", ["a", "b"]).ok()
}

impl Srb {
    /// Build from reference tables and the burn-rate factor.
    pub fn new(
        count: u32,
        nozzle_exit_area_m2: f64,
        separation_thrust_n: f64,
        burn_rate_factor: f64,
        thrust_ref: Table1D,
        flow_ref: Table1D,
    ) -> Self {
        let fused = fuse(&thrust_ref, &flow_ref);
        Srb {
            count,
            nozzle_exit_area_m2,
            separation_thrust_n,
            burn_rate_factor,
            thrust_ref,
            flow_ref,
            fused,
        }
    }

    /// Burn-rate factor for a PMBT: k = exp(s (T - T_ref)) (MODEL.md §4).
    pub fn burn_rate_factor_for(pmbt_f: f64, reference_pmbt_f: f64, sensitivity_per_f: f64) -> f64 {
        (sensitivity_per_f * (pmbt_f - reference_pmbt_f)).exp()
    }

    /// Per-booster vacuum thrust F(t) = k F_ref(k t) \[N\].
    #[inline]
    pub fn thrust_vac_n(&self, t_s: f64) -> f64 {
        self.burn_rate_factor * self.thrust_ref.at(self.burn_rate_factor * t_s)
    }

    /// Per-booster mass flow mdot(t) = k mdot_ref(k t) \[kg/s\].
    #[inline]
    pub fn mass_flow_kg_s(&self, t_s: f64) -> f64 {
        self.burn_rate_factor * self.flow_ref.at(self.burn_rate_factor * t_s)
    }

    /// (F(t), mdot(t)) with caller-held table hints; one lookup when the
    /// thrust and flow tables share their time axis. Same values as
    /// [`Srb::thrust_vac_n`] and [`Srb::mass_flow_kg_s`].
    #[inline]
    pub fn thrust_and_flow(&self, t_s: f64, hints: &[Cell<usize>; 2]) -> (f64, f64) {
        let k = self.burn_rate_factor;
        match &self.fused {
            Some(f) => {
                let [a, b] = f.eval_hinted(k * t_s, &hints[0]);
                (k * a, k * b)
            }
            None => (
                k * self.thrust_ref.eval_hinted(k * t_s, &hints[0])[0],
                k * self.flow_ref.eval_hinted(k * t_s, &hints[1])[0],
            ),
        }
    }

    /// Times (since ignition) at which F(t) or mdot(t) has a kink.
    pub fn breakpoints_s(&self) -> Vec<f64> {
        let k = self.burn_rate_factor;
        self.thrust_ref
            .axis()
            .iter()
            .chain(self.flow_ref.axis())
            .map(|&x| x / k)
            .collect()
    }

    /// SRB separation t_sep (since ignition): the first time after `t_lo_s`
    /// at which F(t) falls to the separation thrust, solved exactly on the
    /// linear table. Case errors if F(t_lo) is already at or below it, or if
    /// it never falls that far (MODEL.md §5.4).
    pub fn separation_time_s(&self, t_lo_s: f64) -> Result<f64, CaseError> {
        let k = self.burn_rate_factor;
        // F(t) <= sep  <=>  F_ref(k t) <= sep / k.
        let thr = self.separation_thrust_n / k;
        let tau_lo = k * t_lo_s;
        let f_lo = self.thrust_ref.at(tau_lo);
        if f_lo <= thr {
            return Err(CaseError::invalid(
                "vehicle.srb.separation_thrust_n",
                format!(
                    "booster thrust at liftoff ({:.1} N) is already at or below the separation thrust ({} N)",
                    k * f_lo,
                    self.separation_thrust_n
                ),
            ));
        }
        let mut a = tau_lo;
        let mut fa = f_lo;
        for (x, v) in self.thrust_ref.points() {
            if x <= tau_lo {
                continue;
            }
            let fb = v[0];
            if fb <= thr {
                let tau = a + (fa - thr) / (fa - fb) * (x - a);
                return Ok(tau / k);
            }
            a = x;
            fa = fb;
        }
        Err(CaseError::invalid(
            "vehicle.srb.separation_thrust_n",
            format!(
                "booster thrust never falls to the separation thrust ({} N); its last value is {:.1} N",
                self.separation_thrust_n,
                k * fa
            ),
        ))
    }
}

/// The core stage's engines.
#[derive(Debug, Clone, PartialEq)]
pub struct Core {
    /// Number of engines n_eng.
    pub count: u32,
    /// Nozzle exit area per engine \[m^2\].
    pub nozzle_exit_area_m2: f64,
    /// Maximum power level \[%\].
    pub max_throttle_pct: f64,
    thrust: Table1D,
    flow: Table1D,
    fused: Option<Table<2>>,
}

impl Core {
    /// Build from the per-engine tables over throttle.
    pub fn new(
        count: u32,
        nozzle_exit_area_m2: f64,
        max_throttle_pct: f64,
        thrust: Table1D,
        flow: Table1D,
    ) -> Self {
        let fused = fuse(&thrust, &flow);
        Core {
            count,
            nozzle_exit_area_m2,
            max_throttle_pct,
            thrust,
            flow,
            fused,
        }
    }

    /// Per-engine vacuum thrust at a throttle \[N\].
    #[inline]
    pub fn thrust_vac_n(&self, throttle_pct: f64) -> f64 {
        self.thrust.at(throttle_pct)
    }

    /// Per-engine mass flow at a throttle \[kg/s\].
    #[inline]
    pub fn mass_flow_kg_s(&self, throttle_pct: f64) -> f64 {
        self.flow.at(throttle_pct)
    }

    /// (per-engine thrust, flow) at a throttle with caller-held hints; one
    /// lookup when the two tables share their throttle axis.
    #[inline]
    pub fn thrust_and_flow(&self, throttle_pct: f64, hints: &[Cell<usize>; 2]) -> (f64, f64) {
        match &self.fused {
            Some(f) => {
                let [a, b] = f.eval_hinted(throttle_pct, &hints[0]);
                (a, b)
            }
            None => (
                self.thrust.eval_hinted(throttle_pct, &hints[0])[0],
                self.flow.eval_hinted(throttle_pct, &hints[1])[0],
            ),
        }
    }

    /// Throttle values at which thrust or flow has a kink.
    pub fn breakpoints_pct(&self) -> Vec<f64> {
        self.thrust
            .axis()
            .iter()
            .chain(self.flow.axis())
            .copied()
            .collect()
    }
}

/// Where the core throttle comes from before liftoff.
#[derive(Debug, Clone, Copy)]
pub enum PreLiftoffThrottle<'a> {
    /// The mission's schedule over time since SRB ignition.
    Schedule(&'a Table1D),
    /// A constant (flying a Chi Table: its first row's throttle).
    Constant(f64),
}

impl PreLiftoffThrottle<'_> {
    fn at(&self, t_s: f64) -> f64 {
        match self {
            PreLiftoffThrottle::Schedule(t) => t.at(t_s),
            PreLiftoffThrottle::Constant(c) => *c,
        }
    }
}

/// The vehicle on the pad: delivered thrust and flow as functions of time at
/// a fixed ambient pressure, and the exact pre-liftoff mass integral.
pub struct Pad<'a> {
    srb: &'a Srb,
    core: &'a Core,
    throttle: PreLiftoffThrottle<'a>,
    pressure_pa: f64,
    /// Piece boundaries, sorted, starting at 0.
    breaks: Vec<f64>,
    /// Mass at each boundary.
    mass_at_break: Vec<f64>,
}

/// Liftoff: time since SRB ignition and mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Liftoff {
    /// t_lo \[s since SRB ignition\].
    pub time_s: f64,
    /// m(t_lo) \[kg\].
    pub mass_kg: f64,
}

impl<'a> Pad<'a> {
    /// Set up the pad problem. Pieces are split at every SRB table time / k,
    /// every throttle-schedule time and every time the schedule crosses a
    /// throttle-table breakpoint, so all flows are linear on each piece and
    /// the trapezoid rule is exact (MODEL.md §4 "Mass").
    pub fn new(
        srb: &'a Srb,
        core: &'a Core,
        throttle: PreLiftoffThrottle<'a>,
        pressure_pa: f64,
        ignition_mass_kg: f64,
    ) -> Self {
        let mut b: Vec<f64> = srb.breakpoints_s();
        if let PreLiftoffThrottle::Schedule(sched) = throttle {
            b.extend_from_slice(sched.axis());
            let levels = core.breakpoints_pct();
            let pts: Vec<(f64, f64)> = sched.points().map(|(x, v)| (x, v[0])).collect();
            for w in pts.windows(2) {
                let ((t0, u0), (t1, u1)) = (w[0], w[1]);
                #[allow(clippy::float_cmp)] // a flat segment crosses nothing
                if u0 == u1 {
                    continue;
                }
                for &c in &levels {
                    let s = (c - u0) / (u1 - u0);
                    if s > 0.0 && s < 1.0 {
                        b.push(t0 + s * (t1 - t0));
                    }
                }
            }
        }
        b.retain(|&x| x > 0.0 && x.is_finite());
        b.push(0.0);
        b.sort_by(f64::total_cmp);
        b.dedup();
        let mut pad = Pad {
            srb,
            core,
            throttle,
            pressure_pa,
            breaks: b,
            mass_at_break: Vec::new(),
        };
        let mut m = vec![ignition_mass_kg];
        for w in pad.breaks.windows(2) {
            let prev = *m.last().unwrap_or(&ignition_mass_kg);
            m.push(prev - 0.5 * (pad.flow_kg_s(w[0]) + pad.flow_kg_s(w[1])) * (w[1] - w[0]));
        }
        pad.mass_at_break = m;
        pad
    }

    /// Total delivered thrust at time t on the pad \[N\].
    pub fn thrust_n(&self, t_s: f64) -> f64 {
        let tau = self.throttle.at(t_s);
        self.srb.count as f64
            * (self.srb.thrust_vac_n(t_s) - self.pressure_pa * self.srb.nozzle_exit_area_m2)
            + self.core.count as f64
                * (self.core.thrust_vac_n(tau) - self.pressure_pa * self.core.nozzle_exit_area_m2)
    }

    /// Total mass flow at time t \[kg/s\].
    pub fn flow_kg_s(&self, t_s: f64) -> f64 {
        let tau = self.throttle.at(t_s);
        self.srb.count as f64 * self.srb.mass_flow_kg_s(t_s)
            + self.core.count as f64 * self.core.mass_flow_kg_s(tau)
    }

    /// m(t) for t >= 0: the exact integral of the piecewise-linear flows.
    pub fn mass_kg(&self, t_s: f64) -> f64 {
        let i = self.breaks.partition_point(|&b| b <= t_s).saturating_sub(1);
        let a = self.breaks[i];
        self.mass_at_break[i] - 0.5 * (self.flow_kg_s(a) + self.flow_kg_s(t_s)) * (t_s - a)
    }

    fn excess_n(&self, t_s: f64) -> f64 {
        self.thrust_n(t_s) - self.mass_kg(t_s) * G0_M_S2
    }

    /// Liftoff: the first t >= 0 with delivered thrust >= m(t) g0, located to
    /// 1e-9 s and taking the end where thrust >= weight (MODEL.md §5.1).
    pub fn liftoff(&self) -> Result<Liftoff, CaseError> {
        let done = |t: f64| Liftoff {
            time_s: t,
            mass_kg: self.mass_kg(t),
        };
        if self.excess_n(0.0) >= 0.0 {
            return Ok(done(0.0));
        }
        let no_liftoff = || {
            CaseError::invalid(
                "vehicle",
                "delivered thrust never reaches the vehicle's weight on the pad (no liftoff)",
            )
        };
        // On each piece the excess is a quadratic in t (linear thrust minus
        // g0 times a quadratic mass), so three samples determine it exactly.
        let mut ends: Vec<f64> = self.breaks.clone();
        // Beyond the last kink everything is linear: liftoff (if any) comes
        // before the mass runs out at the constant flow.
        let last = *ends.last().unwrap_or(&0.0);
        let f_last = self.flow_kg_s(last);
        let m_last = self.mass_kg(last);
        if f_last > 0.0 {
            ends.push(last + m_last / f_last);
        } else {
            // No flow: nothing changes after the last kink.
            ends.push(last + 1.0);
        }
        for w in ends.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (ga, gb) = (self.excess_n(a), self.excess_n(b));
            let hi = if gb >= 0.0 {
                Some(b)
            } else {
                // Interior maximum of the quadratic?
                let mid = 0.5 * (a + b);
                let gm = self.excess_n(mid);
                let c2 = 2.0 * (ga - 2.0 * gm + gb) / ((b - a) * (b - a));
                if c2 < 0.0 {
                    let c1 = (gb - ga) / (b - a) - c2 * (a + b);
                    let tv = -c1 / (2.0 * c2);
                    (tv > a && tv < b && self.excess_n(tv) >= 0.0).then_some(tv)
                } else {
                    None
                }
            };
            if let Some(mut hi) = hi {
                if self.mass_kg(hi) <= 0.0 {
                    return Err(no_liftoff());
                }
                let mut lo = a;
                while hi - lo > 1e-9 {
                    let mid = 0.5 * (lo + hi);
                    if self.excess_n(mid) >= 0.0 {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                return Ok(done(hi));
            }
        }
        Err(no_liftoff())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::{assert_abs_diff_eq, assert_relative_eq};

    fn srb(k: f64) -> Srb {
        Srb::new(
            2,
            0.0,
            1.0e5,
            k,
            Table1D::new1(
                &[0.0, 0.5, 50.0, 100.0, 110.0],
                &[0.0, 1.0e7, 8.0e6, 9.0e6, 0.0],
                "t",
                "F",
            )
            .unwrap(),
            Table1D::new1(
                &[0.0, 0.5, 50.0, 100.0, 110.0],
                &[0.0, 3.8e3, 3.0e3, 3.4e3, 0.0],
                "t",
                "m",
            )
            .unwrap(),
        )
    }

    fn core() -> Core {
        Core::new(
            4,
            0.0,
            109.0,
            Table1D::new1(&[0.0, 109.0], &[0.0, 2.279e6], "tau", "F").unwrap(),
            Table1D::new1(&[0.0, 109.0], &[0.0, 514.5], "tau", "m").unwrap(),
        )
    }

    /// The burn-rate scaling moves thrust in time but keeps the total
    /// impulse and the propellant: integral of k F_ref(k t) dt = integral of
    /// F_ref. Integrated here with the trapezoid rule on a 1 ms grid (exact
    /// up to the kinks that fall between samples: tolerance 1e-6 relative).
    #[test]
    fn pmbt_factor_conserves_impulse() {
        let base = srb(1.0);
        let warm = srb(Srb::burn_rate_factor_for(90.0, 60.0, 0.001));
        assert!(warm.burn_rate_factor > 1.0);
        let integrate = |f: &dyn Fn(f64) -> f64| {
            let n = 150_000;
            let h = 150.0 / n as f64;
            (0..n)
                .map(|i| 0.5 * (f(i as f64 * h) + f((i + 1) as f64 * h)) * h)
                .sum::<f64>()
        };
        let i0 = integrate(&|t| base.thrust_vac_n(t));
        let i1 = integrate(&|t| warm.thrust_vac_n(t));
        let p0 = integrate(&|t| base.mass_flow_kg_s(t));
        let p1 = integrate(&|t| warm.mass_flow_kg_s(t));
        assert_relative_eq!(i1, i0, max_relative = 1e-6);
        assert_relative_eq!(p1, p0, max_relative = 1e-6);
        // And it is delivered faster: the warm motor burns out earlier.
        assert!(warm.separation_time_s(0.1).unwrap() < base.separation_time_s(0.1).unwrap());
    }

    #[test]
    fn separation_is_exact_on_the_table() {
        let s = srb(1.0);
        // Between 100 s (9e6) and 110 s (0): 1e5 reached at 110 - 10 * 1e5/9e6.
        assert_abs_diff_eq!(
            s.separation_time_s(0.2).unwrap(),
            110.0 - 10.0 * 1.0e5 / 9.0e6,
            epsilon = 1e-12
        );
        // Scaled: F(t) = k F_ref(k t) = sep  <=>  F_ref(k t) = sep / k.
        let k = 1.03;
        let w = srb(k);
        let tau = 100.0 + 10.0 * (9.0e6 - 1.0e5 / k) / 9.0e6;
        assert_abs_diff_eq!(w.separation_time_s(0.2).unwrap(), tau / k, epsilon = 1e-12);
    }

    #[test]
    fn separation_case_errors() {
        let mut s = srb(1.0);
        s.separation_thrust_n = 2.0e7;
        assert!(s
            .separation_time_s(1.0)
            .unwrap_err()
            .to_string()
            .contains("already at or below"));
        let never = Srb::new(
            2,
            0.0,
            1.0e5,
            1.0,
            Table1D::new1(&[0.0, 1.0, 100.0], &[0.0, 1.0e7, 5.0e6], "t", "F").unwrap(),
            Table1D::new1(&[0.0], &[1.0], "t", "m").unwrap(),
        );
        assert!(never
            .separation_time_s(0.5)
            .unwrap_err()
            .to_string()
            .contains("never falls"));
    }

    /// The pad mass is the exact integral of the flows: check it against a
    /// fine trapezoid sum of the same functions (1 us grid).
    #[test]
    fn pad_mass_is_the_flow_integral() {
        let s = srb(1.02);
        let c = core();
        let sched = Table1D::new1(&[0.0, 0.3, 5.0], &[100.0, 109.0, 60.0], "t", "tau").unwrap();
        let pad = Pad::new(
            &s,
            &c,
            PreLiftoffThrottle::Schedule(&sched),
            101325.0,
            2.6e6,
        );
        let t_end = 2.0;
        let n = 2_000_000;
        let h = t_end / n as f64;
        let burned: f64 = (0..n)
            .map(|i| 0.5 * (pad.flow_kg_s(i as f64 * h) + pad.flow_kg_s((i + 1) as f64 * h)) * h)
            .sum();
        assert_relative_eq!(pad.mass_kg(t_end), 2.6e6 - burned, max_relative = 1e-12);
    }

    #[test]
    fn liftoff_is_where_thrust_meets_weight() {
        let s = srb(1.0);
        let c = core();
        let sched = Table1D::new1(&[0.0], &[109.0], "t", "tau").unwrap();
        let pad = Pad::new(
            &s,
            &c,
            PreLiftoffThrottle::Schedule(&sched),
            101325.0,
            2.6e6,
        );
        let lo = pad.liftoff().unwrap();
        assert!(lo.time_s > 0.0 && lo.time_s < 0.5);
        assert!(pad.thrust_n(lo.time_s) >= lo.mass_kg * G0_M_S2);
        assert!(pad.thrust_n(lo.time_s - 1e-9) < pad.mass_kg(lo.time_s - 1e-9) * G0_M_S2);
        // Too heavy for the boosters, and no core thrust to lift it once
        // they burn out: never lifts off.
        let dead_core = Core::new(
            4,
            0.0,
            109.0,
            Table1D::new1(&[0.0], &[0.0], "tau", "F").unwrap(),
            Table1D::new1(&[0.0], &[0.0], "tau", "m").unwrap(),
        );
        let heavy = Pad::new(
            &s,
            &dead_core,
            PreLiftoffThrottle::Schedule(&sched),
            101325.0,
            3.0e6,
        );
        assert!(heavy.liftoff().is_err());
    }
}
