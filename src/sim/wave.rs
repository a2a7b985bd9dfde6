//! The hammer and the rod as elastic bars (model.md §6b): two 1-D bars of one steel, the
//! hammer (length L, area A_h) above the rod (length l, area a), with gravity on every part,
//! a compression-only hammer–anvil contact and a given force at the rod's bottom end.
//!
//! Each bar is solved by characteristics on a fixed grid with Δx = c·Δt: with N the axial
//! force (compression positive), v the velocity (downwards positive) and Z = A·√(Eρ),
//! the invariants P = N + Z·v and M = N − Z·v travel down and up one cell per sub-step
//! unchanged, so the wave transport is exact. Gravity is a half kick of every cell before
//! and after the transport (P += Z·g·Δt/2, M −= Z·g·Δt/2), which keeps a bar standing
//! under its weight exactly in its static state. The ends are met in between: a free
//! end reflects (N = 0), the bottom end carries the given force, and the hammer–anvil
//! interface is either in contact (equal N and v) or apart (two free ends). Within a
//! sub-step the ends' forces and velocities are constant, so the bars' energy changes by
//! the ends' work and the weights' work exactly, up to round-off.
//!
//! A DEM step of any Δt advances the bars by whole sub-steps past its end
//! ([`Bars::advance_to`]) and reads the bottom end there by interpolation: the end's
//! displacement is piecewise linear in time, so that is exact for the bars.

/// What the bars are made of and how long they are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarParams {
    /// Young's modulus E of the steel, Pa.
    pub modulus: f64,
    /// Density ρ_r of the steel, kg/m³.
    pub density: f64,
    /// Hammer length L, m.
    pub hammer_length: f64,
    /// Hammer area A_h, m².
    pub hammer_area: f64,
    /// Rod length l, m.
    pub rod_length: f64,
    /// Rod area a, m².
    pub rod_area: f64,
    /// Gravity, m/s² (downwards).
    pub gravity: f64,
    /// Largest cell length Δx, m (the sub-step is Δx/c).
    pub max_cell: f64,
}

impl BarParams {
    /// Wave speed c = √(E/ρ).
    pub fn wave_speed(&self) -> f64 {
        (self.modulus / self.density).sqrt()
    }

    /// The grid: cells in the hammer and in the rod, and Δx. The hammer takes a whole number
    /// of cells no longer than `max_cell`; among up to eight times that many, the first
    /// that also divides the rod into whole cells is chosen (Table 3's lengths are all
    /// multiples of 1 cm). Failing that the rod's last cell is rounded, and
    /// [`Bars::rod_length_error`] says by how much.
    pub fn grid(&self) -> (usize, usize, f64) {
        let n0 = (self.hammer_length / self.max_cell).ceil().max(1.0) as usize;
        for n in n0..=8 * n0 {
            let dx = self.hammer_length / n as f64;
            let cells = self.rod_length / dx;
            if (cells - cells.round()).abs() < 1e-6 * cells.max(1.0) && cells.round() >= 1.0 {
                return (n, cells.round() as usize, dx);
            }
        }
        let dx = self.hammer_length / n0 as f64;
        (n0, (self.rod_length / dx).round().max(1.0) as usize, dx)
    }
}

/// How the hammer starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HammerStart {
    /// No hammer: the rod's top is free.
    Lifted,
    /// Unstressed, in contact with the anvil, every part moving down at this speed (m/s).
    Struck(f64),
    /// At rest on the anvil in its static state, its weight carried by the rod.
    Resting,
}

/// The rod's bottom end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bottom {
    /// Compressive force N at the end (the soil's reaction, upwards on the rod), N.
    Force(f64),
    /// Held still.
    Fixed,
}

/// One hammer impact: contact from `start` to `end` (bar time, s; `None` while it lasts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impact {
    pub start: f64,
    pub end: Option<f64>,
    /// Largest contact force during the impact, N.
    pub peak_force: f64,
    /// Closing speed of the hammer on the anvil as it struck, m/s.
    pub speed: f64,
    /// The hammer's work on the rod during the impact, J.
    pub work: f64,
    /// The hammer's mean velocity less the rod's as it struck, m/s: small when the hammer
    /// rides the rod and a passing wave opens and closes the contact.
    pub body_speed: f64,
}

/// One bar: P and M per cell, cell 0 at the top. Each is a ring (the transport moves its
/// head, not its values) stored less an offset that carries gravity's kicks, with a running
/// sum: a sub-step costs the same for any number of cells unless the settling damps it.
#[derive(Debug, Clone)]
struct Bar {
    z: f64,
    cell_mass: f64,
    p: Vec<f64>,
    m: Vec<f64>,
    /// Slots of cell 0 in `p` and `m`.
    head_p: usize,
    head_m: usize,
    /// P = p[slot] + off_p, M = m[slot] + off_m.
    off_p: f64,
    off_m: f64,
    /// Σ p and Σ m over the slots.
    sum_p: f64,
    sum_m: f64,
}

impl Bar {
    fn new(z: f64, cell_mass: f64, cells: usize) -> Self {
        Bar {
            z,
            cell_mass,
            p: vec![0.0; cells],
            m: vec![0.0; cells],
            head_p: 0,
            head_m: 0,
            off_p: 0.0,
            off_m: 0.0,
            sum_p: 0.0,
            sum_m: 0.0,
        }
    }

    fn cells(&self) -> usize {
        self.p.len()
    }

    /// Cell k's P and M.
    #[inline]
    fn pm(&self, k: usize) -> (f64, f64) {
        let n = self.cells();
        let (ip, im) = ((self.head_p + k) % n, (self.head_m + k) % n);
        (self.p[ip] + self.off_p, self.m[im] + self.off_m)
    }

    /// Set every cell from (P, M) of cell k, and the sums.
    fn set_all(&mut self, f: impl Fn(usize) -> (f64, f64)) {
        let n = self.cells();
        let (mut sp, mut sm) = (0.0, 0.0);
        for k in 0..n {
            let (p, m) = f(k);
            let (ip, im) = ((self.head_p + k) % n, (self.head_m + k) % n);
            self.p[ip] = p - self.off_p;
            self.m[im] = m - self.off_m;
            sp += self.p[ip];
            sm += self.m[im];
        }
        self.sum_p = sp;
        self.sum_m = sm;
    }

    /// Static state under its weight with `top` (N) pushing on its top: N at cell k's
    /// centre = top + (k + ½)·m_cell·g; v = 0.
    fn set_static(&mut self, top: f64, g: f64) {
        let w = self.cell_mass * g;
        self.set_all(|k| {
            let n = top + (k as f64 + 0.5) * w;
            (n, n)
        });
    }

    fn set_moving(&mut self, v: f64) {
        let z = self.z;
        self.set_all(|_| (z * v, -z * v));
    }

    fn mass(&self) -> f64 {
        self.cell_mass * self.cells() as f64
    }

    /// Σ v over the cells.
    fn sum_velocity(&self) -> f64 {
        let n = self.cells() as f64;
        (self.sum_p + n * self.off_p - self.sum_m - n * self.off_m) / (2.0 * self.z)
    }

    /// Velocity of every cell raised by `dv`; returns the work done, Σ m·dv·(v + dv/2).
    fn kick(&mut self, dv: f64) -> f64 {
        let sum_v = self.sum_velocity();
        self.off_p += self.z * dv;
        self.off_m -= self.z * dv;
        self.cell_mass * dv * (sum_v + 0.5 * dv * self.cells() as f64)
    }

    /// One cell of transport: P down, M up, with `p_top` entering at the top and `m_bottom`
    /// at the bottom.
    fn transport(&mut self, p_top: f64, m_bottom: f64) {
        let n = self.cells();
        // The bottom cell's P slot becomes the top cell's.
        let slot = (self.head_p + n - 1) % n;
        let stored = p_top - self.off_p;
        self.sum_p += stored - self.p[slot];
        self.p[slot] = stored;
        self.head_p = slot;
        // The top cell's M slot becomes the bottom cell's.
        let slot = self.head_m;
        let stored = m_bottom - self.off_m;
        self.sum_m += stored - self.m[slot];
        self.m[slot] = stored;
        self.head_m = (slot + 1) % n;
    }

    fn force(&self, k: usize) -> f64 {
        let (p, m) = self.pm(k);
        0.5 * (p + m)
    }

    /// (P, M) of every cell, top first.
    fn each(&self, mut f: impl FnMut(f64, f64)) {
        let n = self.cells();
        let (mut ip, mut im) = (self.head_p, self.head_m);
        for _ in 0..n {
            f(self.p[ip] + self.off_p, self.m[im] + self.off_m);
            ip = if ip + 1 == n { 0 } else { ip + 1 };
            im = if im + 1 == n { 0 } else { im + 1 };
        }
    }

    fn kinetic(&self) -> f64 {
        let mut s = 0.0;
        self.each(|p, m| s += (p - m) * (p - m));
        0.5 * self.cell_mass * s / (4.0 * self.z * self.z)
    }

    fn strain(&self) -> f64 {
        let mut s = 0.0;
        self.each(|p, m| s += (p + m) * (p + m));
        0.5 * self.cell_mass / (self.z * self.z) * s / 4.0
    }

    fn mean_velocity(&self) -> f64 {
        self.sum_velocity() / self.cells() as f64
    }

    fn max_speed(&self) -> f64 {
        let mut s: f64 = 0.0;
        self.each(|p, m| s = s.max((p - m).abs()));
        s / (2.0 * self.z)
    }

    /// The settling's damping of the bar's rigid motion, after a sub-step that began with
    /// mean velocity `mean0`: local damping α on its net force, as the rigid rod is damped.
    /// Every cell's velocity moves alike, through the offsets. Returns the energy removed.
    fn damp_rigid(&mut self, mean0: f64, alpha: f64) -> f64 {
        let sum_v = self.sum_velocity();
        let n = self.cells() as f64;
        let mean = sum_v / n;
        let d = -alpha * (mean - mean0).abs() * mean0.signum();
        self.off_p += self.z * d;
        self.off_m -= self.z * d;
        -self.cell_mass * (d * sum_v + 0.5 * d * d * n)
    }

    /// The settling's damping of the bar's vibration about its rigid motion: decayed by
    /// `decay`. (Cell by cell, local damping would not do: a wave front changes a cell's
    /// velocity by its whole jump in one sub-step, and α·|F| against it then overshoots and
    /// feeds energy in.) Returns the energy removed.
    fn damp_vibration(&mut self, decay: f64) -> f64 {
        let mean = self.mean_velocity();
        // In Z·v: P' = P + Z·δv and M' = M − Z·δv, δv = (1 − decay)·(mean − v) per cell.
        let (n, z, op, om) = (self.cells(), self.z, self.off_p, self.off_m);
        let (zmean, keep) = (z * mean, 1.0 - decay);
        let (mut ip, mut im) = (self.head_p, self.head_m);
        let (mut sp, mut sm, mut removed) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let (p, m) = (self.p[ip] + op, self.m[im] + om);
            // Z·v and Z·(v' − v).
            let zv = 0.5 * (p - m);
            let dzv = keep * (zmean - zv);
            removed -= dzv * (2.0 * zv + dzv);
            self.p[ip] += dzv;
            self.m[im] -= dzv;
            sp += self.p[ip];
            sm += self.m[im];
            ip = if ip + 1 == n { 0 } else { ip + 1 };
            im = if im + 1 == n { 0 } else { im + 1 };
        }
        self.sum_p = sp;
        self.sum_m = sm;
        0.5 * self.cell_mass * removed / (z * z)
    }
}

/// The energy terms of the bars since they were set up, J.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BarWork {
    /// W_H = ∫F_top·v_top dt: the hammer's work on the rod.
    pub top: f64,
    /// Work of the rod's weight, U_R.
    pub rod_gravity: f64,
    /// Work of the hammer's weight.
    pub hammer_gravity: f64,
    /// Work of the bottom end's force on the rod (negative while the rod drives into it).
    pub bottom: f64,
    /// Dissipated by local damping in the rod and in the hammer.
    pub rod_damping: f64,
    pub hammer_damping: f64,
}

/// The hammer and the rod.
#[derive(Debug, Clone)]
pub struct Bars {
    hammer: Option<Bar>,
    rod: Bar,
    dt: f64,
    dx: f64,
    rod_length_error: f64,
    g: f64,
    /// Sub-steps done.
    steps: u64,
    /// Gap between the hammer's bottom and the rod's top, m (0 in contact).
    gap: f64,
    in_contact: bool,
    /// Displacements (down) of the rod's bottom and top and of the hammer's bottom, m.
    u_bottom: f64,
    u_top: f64,
    u_hammer: f64,
    /// The last sub-step's end forces and velocities.
    v_bottom: f64,
    f_bottom: f64,
    f_top: f64,
    v_top: f64,
    /// Local damping α (0 in the dynamic stage).
    damping: f64,
    work: BarWork,
    impacts: Vec<Impact>,
    initial: BarEnergies,
}

impl Bars {
    /// The bars at bar time 0. The rod is unstressed and still (`standing = false`) or in
    /// its static state on its bottom end under its weight and the hammer's if it rests.
    pub fn new(p: &BarParams, hammer: HammerStart, standing: bool) -> Self {
        let (nh, nr, dx) = p.grid();
        let c = p.wave_speed();
        let zq = (p.modulus * p.density).sqrt();
        let g = p.gravity;
        let mut rod = Bar::new(zq * p.rod_area, p.density * p.rod_area * dx, nr);
        let mut bar_h = Bar::new(zq * p.hammer_area, p.density * p.hammer_area * dx, nh);
        let mut top = 0.0;
        let (gap, in_contact) = match hammer {
            HammerStart::Lifted => (f64::INFINITY, false),
            HammerStart::Struck(v0) => {
                bar_h.set_moving(v0);
                (0.0, true)
            }
            HammerStart::Resting => {
                bar_h.set_static(0.0, g);
                top = bar_h.mass() * g;
                (0.0, true)
            }
        };
        if standing {
            rod.set_static(top, g);
        }
        let mut impacts = Vec::new();
        if let HammerStart::Struck(v0) = hammer {
            impacts.push(Impact {
                start: 0.0,
                end: None,
                peak_force: 0.0,
                speed: v0,
                work: 0.0,
                body_speed: v0,
            });
        }
        let f_bottom = if standing { top + rod.mass() * g } else { 0.0 };
        let mut bars = Bars {
            hammer: (hammer != HammerStart::Lifted).then_some(bar_h),
            rod_length_error: nr as f64 * dx - p.rod_length,
            rod,
            dt: dx / c,
            dx,
            g,
            steps: 0,
            gap,
            in_contact,
            u_bottom: 0.0,
            u_top: 0.0,
            u_hammer: 0.0,
            v_bottom: 0.0,
            f_bottom,
            f_top: top,
            v_top: 0.0,
            damping: 0.0,
            work: BarWork::default(),
            impacts,
            initial: BarEnergies::default(),
        };
        bars.initial = bars.energies();
        bars
    }

    /// The energies at bar time 0.
    pub fn initial_energies(&self) -> BarEnergies {
        self.initial
    }

    /// The sub-step Δt = Δx/c, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The cell length Δx, m.
    pub fn dx(&self) -> f64 {
        self.dx
    }

    /// Cells in the hammer and in the rod.
    pub fn cells(&self) -> (usize, usize) {
        (self.hammer.as_ref().map_or(0, Bar::cells), self.rod.cells())
    }

    /// The grid's rod length minus the rod's, m (0 when Δx divides both bars).
    pub fn rod_length_error(&self) -> f64 {
        self.rod_length_error
    }

    /// Bar time: sub-steps done × Δt, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// Local damping α on every cell (the settling stage's; 0 for none).
    pub fn set_damping(&mut self, alpha: f64) {
        self.damping = alpha;
    }

    /// Masses of the hammer and the rod, kg.
    pub fn masses(&self) -> (f64, f64) {
        (self.hammer.as_ref().map_or(0.0, Bar::mass), self.rod.mass())
    }

    /// One sub-step with the bottom end as given.
    pub fn step(&mut self, bottom: Bottom) {
        let dt = self.dt;
        let dv = 0.5 * self.g * dt;
        let damp = self.damping > 0.0;
        let mean0 = if damp {
            self.mean_velocities()
        } else {
            (0.0, 0.0)
        };
        self.work.rod_gravity += self.rod.kick(dv);
        if let Some(h) = &mut self.hammer {
            self.work.hammer_gravity += h.kick(dv);
        }
        // The rod's top against the hammer's bottom.
        let zr = self.rod.z;
        let m_in = self.rod.pm(0).1;
        let rod_mean = self.rod.mean_velocity();
        let (f_top, p_out) = match &mut self.hammer {
            None => (0.0, -m_in),
            Some(h) => {
                let zh = h.z;
                let p_in = h.pm(h.cells() - 1).0;
                let v_h_free = p_in / zh;
                let v_r_free = -m_in / zr;
                let closing = self.gap + (v_r_free - v_h_free) * dt;
                let (f, m_out) = if closing < 0.0 {
                    let f = (zr * p_in + zh * m_in) / (zr + zh);
                    self.gap = 0.0;
                    (f, 2.0 * f - p_in)
                } else {
                    self.gap = closing;
                    (0.0, -p_in)
                };
                let v_hb = (p_in - m_out) / (2.0 * zh);
                self.u_hammer += v_hb * dt;
                let m_top = -h.pm(0).1;
                h.transport(m_top, m_out);
                let t = self.steps as f64 * dt;
                let touching = closing < 0.0;
                if touching && !self.in_contact {
                    self.impacts.push(Impact {
                        start: t,
                        end: None,
                        peak_force: 0.0,
                        speed: v_h_free - v_r_free,
                        work: 0.0,
                        body_speed: h.mean_velocity() - rod_mean,
                    });
                } else if !touching && self.in_contact {
                    if let Some(last) = self.impacts.last_mut() {
                        last.end = Some(t);
                    }
                }
                if touching {
                    if let Some(last) = self.impacts.last_mut() {
                        last.peak_force = last.peak_force.max(f);
                    }
                }
                self.in_contact = touching;
                (f, 2.0 * f - m_in)
            }
        };
        let v_top = (p_out - m_in) / (2.0 * zr);
        if self.in_contact {
            if let Some(last) = self.impacts.last_mut() {
                last.work += f_top * v_top * dt;
            }
        }
        // The bottom end.
        let p_in = self.rod.pm(self.rod.cells() - 1).0;
        let (f_bot, v_bot) = match bottom {
            Bottom::Force(f) => (f, (p_in - f) / zr),
            Bottom::Fixed => (p_in, 0.0),
        };
        let m_out = 2.0 * f_bot - p_in;
        self.rod.transport(p_out, m_out);
        self.work.top += f_top * v_top * dt;
        self.work.bottom -= f_bot * v_bot * dt;
        self.u_top += v_top * dt;
        self.u_bottom += v_bot * dt;
        (self.f_top, self.v_top, self.f_bottom, self.v_bottom) = (f_top, v_top, f_bot, v_bot);
        self.work.rod_gravity += self.rod.kick(dv);
        if let Some(h) = &mut self.hammer {
            self.work.hammer_gravity += h.kick(dv);
        }
        if damp {
            let alpha = self.damping;
            self.work.rod_damping += self.rod.damp_rigid(mean0.1, alpha);
            if let Some(h) = &mut self.hammer {
                self.work.hammer_damping += h.damp_rigid(mean0.0, alpha);
            }
            // Vibration decays at γ = 2α·ω_1, ω_1 = πc/length the bar's first free mode (a
            // damping ratio α on that mode, less on the others), every sub-step: applied
            // less often it lags the waves it damps and leaves the bars short of their
            // static state.
            let decay = |cells: usize| (-2.0 * alpha * std::f64::consts::PI / cells as f64).exp();
            let nr = self.rod.cells();
            self.work.rod_damping += self.rod.damp_vibration(decay(nr));
            if let Some(h) = &mut self.hammer {
                let nh = h.cells();
                self.work.hammer_damping += h.damp_vibration(decay(nh));
            }
        }
        self.steps += 1;
    }

    /// Sub-steps until bar time reaches `t` (s) with the bottom end as given (the last one
    /// may end past `t`, by less than a sub-step).
    pub fn advance_to(&mut self, t: f64, bottom: Bottom) {
        while self.time() < t {
            self.step(bottom);
        }
    }

    /// The bottom end's displacement (down) at bar time `t` within the last sub-step, m.
    pub fn bottom_displacement_at(&self, t: f64) -> f64 {
        self.u_bottom - self.v_bottom * (self.time() - t).max(0.0)
    }

    /// The last sub-step's bottom end velocity (down), m/s, and its force, N.
    pub fn bottom(&self) -> (f64, f64) {
        (self.v_bottom, self.f_bottom)
    }

    /// The last sub-step's force (compression) and velocity (down) at the rod's top.
    pub fn top(&self) -> (f64, f64) {
        (self.f_top, self.v_top)
    }

    /// Displacements (down) of the rod's top and bottom, and of the hammer's bottom, m.
    pub fn displacements(&self) -> (f64, f64, f64) {
        (self.u_top, self.u_bottom, self.u_hammer)
    }

    /// Gap between the hammer and the anvil, m (0 in contact; infinite with no hammer).
    pub fn gap(&self) -> f64 {
        self.gap
    }

    /// The hammer is on the anvil (pressing on it, or touching it and still).
    pub fn in_contact(&self) -> bool {
        self.in_contact
    }

    /// Mean velocities (down) of the hammer and the rod, m/s.
    pub fn mean_velocities(&self) -> (f64, f64) {
        (
            self.hammer.as_ref().map_or(0.0, Bar::mean_velocity),
            self.rod.mean_velocity(),
        )
    }

    /// The largest speed of any cell of the hammer and of the rod, m/s.
    pub fn max_speeds(&self) -> (f64, f64) {
        (
            self.hammer.as_ref().map_or(0.0, Bar::max_speed),
            self.rod.max_speed(),
        )
    }

    /// Kinetic and strain energies of the hammer and of the rod, J.
    pub fn energies(&self) -> BarEnergies {
        BarEnergies {
            hammer_kinetic: self.hammer.as_ref().map_or(0.0, Bar::kinetic),
            hammer_strain: self.hammer.as_ref().map_or(0.0, Bar::strain),
            rod_kinetic: self.rod.kinetic(),
            rod_strain: self.rod.strain(),
        }
    }

    /// The energy terms since bar time 0.
    pub fn work(&self) -> BarWork {
        self.work
    }

    /// The hammer's impacts so far.
    pub fn impacts(&self) -> &[Impact] {
        &self.impacts
    }

    /// Axial force (compression positive) at each rod cell's centre, top first, N.
    pub fn rod_forces(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.rod.cells()).map(|k| self.rod.force(k))
    }
}

/// Kinetic and strain energies of the bars, J.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BarEnergies {
    pub hammer_kinetic: f64,
    pub hammer_strain: f64,
    pub rod_kinetic: f64,
    pub rod_strain: f64,
}

impl BarEnergies {
    pub fn total(&self) -> f64 {
        self.hammer_kinetic + self.hammer_strain + self.rod_kinetic + self.rod_strain
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::sim::driving::{Fairhurst, HammerParams};

    /// Table 3's steel and hammer, rod of length `l`.
    fn table3(l: f64) -> BarParams {
        BarParams {
            modulus: 200e9,
            density: 8050.0,
            hammer_length: 0.97,
            hammer_area: 0.008,
            rod_length: l,
            rod_area: 0.002,
            gravity: 9.8,
            max_cell: 0.005,
        }
    }

    fn fairhurst(p: &BarParams, eta: f64) -> Fairhurst {
        let h = HammerParams {
            drop: 0.76,
            length: p.hammer_length,
            area: p.hammer_area,
            modulus: p.modulus,
            wave_speed: p.wave_speed(),
        };
        Fairhurst::new(&h, eta, p.rod_area, p.density, p.rod_length, p.gravity)
    }

    fn v0(eta: f64) -> f64 {
        eta * (2.0 * 9.8 * 0.76f64).sqrt()
    }

    #[test]
    fn grid_fits_both_bars() {
        for l in [3.0, 5.0, 8.0, 10.0, 12.0] {
            let b = Bars::new(&table3(l), HammerStart::Lifted, false);
            assert!(b.rod_length_error().abs() < 1e-9, "l = {l}");
            assert!(b.dx() <= 0.005 + 1e-12);
            assert!((b.dt() * table3(l).wave_speed() - b.dx()).abs() < 1e-15);
        }
        // A length no grid of up to eight hammer divisions fits: rounded, by under Δx/2.
        let mut p = table3(3.0);
        p.rod_length = 3.0 + std::f64::consts::PI * 1e-4;
        let b = Bars::new(&p, HammerStart::Lifted, false);
        assert!(b.rod_length_error().abs() <= 0.5 * b.dx());
    }

    /// Over t < 2l/c the force at the rod's top is Fairhurst's history: the first pulse
    /// Z_r·v0/(1 + r), then (1 − r)/(1 + r) of the previous one every 2L/c.
    #[test]
    fn top_force_is_fairhurst_until_the_reflection() {
        for eta in [0.7, 1.0] {
            let p = table3(12.0);
            let f = fairhurst(&p, eta);
            let mut b = Bars::new(&p, HammerStart::Struck(v0(eta)), false);
            let dt = b.dt();
            let mut checked = 0;
            while b.time() + dt < f.t_max {
                let mid = b.time() + 0.5 * dt;
                b.step(Bottom::Force(0.0));
                // Within one sub-step of a pulse's edge the two may disagree.
                let edge = (mid / f.pulse).round() * f.pulse;
                if (mid - edge).abs() < 1.5 * dt {
                    continue;
                }
                let expect = f.force(mid);
                let (got, _) = b.top();
                assert!(
                    (got / expect - 1.0).abs() < 5e-3,
                    "η_d = {eta}, t = {mid:e} s: {got} N against {expect} N"
                );
                checked += 1;
            }
            assert!(checked > 2000, "{checked}");
            // The first pulse's value, as model.md §6 gives it at η_d = 1.
            if eta == 1.0 {
                let first = f.f_max;
                assert!((first - 247.8e3).abs() < 100.0);
            }
        }
    }

    /// With the rod's end free, the tension wave reflected there reaches the top at 2l/c
    /// and the hammer leaves the anvil.
    #[test]
    fn hammer_leaves_a_free_rod_at_two_l_over_c() {
        for l in [3.0, 5.0, 10.0] {
            let p = table3(l);
            let mut b = Bars::new(&p, HammerStart::Struck(v0(1.0)), false);
            let t_max = 2.0 * l / p.wave_speed();
            while b.impacts()[0].end.is_none() && b.time() < 2.0 * t_max {
                b.step(Bottom::Force(0.0));
            }
            let end = b.impacts()[0].end.unwrap();
            assert!(
                (end - t_max).abs() <= b.dt() * (1.0 + 1e-9),
                "l = {l}: left at {end:e} s, 2l/c = {t_max:e} s, sub-step {:e} s",
                b.dt()
            );
        }
    }

    /// E_kin + E_strain − (work of the weights and of the ends) stays at its start, over
    /// several impacts, with nothing under the rod and with a constant force under it.
    #[test]
    fn bars_conserve_energy() {
        for bottom in [0.0, 30e3] {
            let p = table3(3.0);
            let mut b = Bars::new(&p, HammerStart::Struck(v0(1.0)), false);
            let e0 = b.energies().total();
            let mut scale = e0;
            for _ in 0..40_000 {
                b.step(Bottom::Force(bottom));
                let w = b.work();
                let e = b.energies().total();
                scale = scale.max(e);
                let balance = e - e0 - (w.rod_gravity + w.hammer_gravity + w.bottom);
                assert!(
                    balance.abs() < 1e-6 * scale,
                    "bottom {bottom} N at t = {:e}: off by {balance:e} J of {scale} J",
                    b.time()
                );
            }
            // Under a force the rod stops and the hammer strikes again: the test crossed
            // separations and impacts.
            if bottom > 0.0 {
                assert!(b.impacts().len() >= 2, "{:?}", b.impacts());
            }
        }
    }

    /// A rod standing on a held end under its weight, and with the hammer resting on it,
    /// stays in its static state.
    #[test]
    fn standing_rod_keeps_its_static_state() {
        for hammer in [HammerStart::Lifted, HammerStart::Resting] {
            let p = table3(10.0);
            let mut b = Bars::new(&p, hammer, true);
            let (m_h, m_r) = b.masses();
            let before: Vec<f64> = b.rod_forces().collect();
            for _ in 0..20_000 {
                b.step(Bottom::Fixed);
            }
            let after: Vec<f64> = b.rod_forces().collect();
            let weight = (m_h + m_r) * p.gravity;
            for (x, y) in before.iter().zip(&after) {
                assert!((x - y).abs() < 1e-9 * weight, "{x} {y}");
            }
            let (_, f_bot) = b.bottom();
            assert!(
                (f_bot / weight - 1.0).abs() < 1e-9,
                "{f_bot} against {weight}"
            );
            let (vh, vr) = b.max_speeds();
            assert!(vh < 1e-9 && vr < 1e-9, "{vh} {vr}");
            assert_eq!(b.in_contact(), hammer == HammerStart::Resting);
        }
    }

    /// With local damping, a struck rod on a held end comes to rest with the hammer resting
    /// on it, and what the damping took closes the energy balance.
    #[test]
    fn damping_brings_the_hammer_to_rest_on_the_anvil() {
        let p = table3(3.0);
        let mut b = Bars::new(&p, HammerStart::Struck(v0(1.0)), true);
        let e0 = b.energies().total();
        b.set_damping(0.7);
        for _ in 0..200_000 {
            b.step(Bottom::Fixed);
        }
        let (vh, vr) = b.max_speeds();
        assert!(vh < 1e-4 && vr < 1e-4, "{vh} {vr}");
        assert!(b.in_contact());
        let (m_h, m_r) = b.masses();
        let (_, f_bot) = b.bottom();
        let weight = (m_h + m_r) * p.gravity;
        assert!(
            (f_bot / weight - 1.0).abs() < 1e-3,
            "{f_bot} against {weight}"
        );
        let w = b.work();
        let e = b.energies().total();
        let balance = e
            - e0
            - (w.rod_gravity + w.hammer_gravity + w.bottom - w.rod_damping - w.hammer_damping);
        assert!(balance.abs() < 1e-6 * e0, "off by {balance:e} J of {e0} J");
        // Nearly all of the hammer's energy went into the damping.
        assert!(w.rod_damping + w.hammer_damping > 0.9 * e0);
    }

    /// A DEM of any Δt coupled through [`Bars::advance_to`]: the bottom end on a spring
    /// F = k·u, read at irregular DEM steps. Over the first pulse after it reaches the
    /// bottom, the end obeys Z·u' + k·u = 2·F_1, so u = (2F_1/k)(1 − e^{−k(t − l/c)/Z}); the
    /// explicit coupling (the force of the last DEM step held over the next) lags that by
    /// under k·Δt/Z of it.
    #[test]
    fn a_spring_under_the_rod_follows_its_closed_form() {
        let f = fairhurst(&table3(3.0), 1.0);
        let mut p = table3(3.0);
        p.gravity = 0.0;
        let z = p.rod_area * (p.modulus * p.density).sqrt();
        // Relaxation time Z/k of half a pulse.
        let k = z / (0.5 * f.pulse);
        let mut b = Bars::new(&p, HammerStart::Struck(v0(1.0)), false);
        let (c, dt_bar) = (p.wave_speed(), b.dt());
        let t_a = p.rod_length / c;
        let (mut t, mut force, mut worst, mut n) = (0.0, 0.0, 0.0f64, 0u64);
        let steps = [0.37, 1.9, 0.8, 3.3];
        let dt_max = 3.3 * dt_bar;
        let u_inf = 2.0 * f.f_max / k;
        while t < t_a + f.pulse {
            t += steps[(n % 4) as usize] * dt_bar;
            n += 1;
            b.advance_to(t, Bottom::Force(force));
            let u = b.bottom_displacement_at(t);
            force = k * u;
            if t > t_a {
                let exact = u_inf * (1.0 - (-k * (t - t_a) / z).exp());
                worst = worst.max((u - exact).abs());
            }
        }
        let bound = k * dt_max / z * u_inf;
        assert!(worst < bound, "off by {worst:e} m, bound {bound:e} m");
    }

    /// The first impact's work on a free rod is the energy of Fairhurst's history as a wave,
    /// Σ F_n²·τ/Z_r up to 2l/c: model.md §9 gives 94 % of m_h·g·h at 3 m and 98 % from 8 m.
    #[test]
    fn the_first_impact_carries_the_wave_energy_bound() {
        for (l, share) in [(3.0, 0.94), (8.0, 0.98), (12.0, 0.98)] {
            let f = fairhurst(&table3(l), 1.0);
            let mut p = table3(l);
            // Without gravity the rod's top moves at F/Z exactly.
            p.gravity = 0.0;
            let z = p.rod_area * (p.modulus * p.density).sqrt();
            let mut b = Bars::new(&p, HammerStart::Struck(v0(1.0)), false);
            while b.impacts()[0].end.is_none() {
                b.step(Bottom::Force(0.0));
            }
            let (mut bound, mut t) = (0.0, 0.0);
            let dt = 1e-8;
            while t < f.t_max {
                bound += f.force(t + 0.5 * dt).powi(2) / z * dt;
                t += dt;
            }
            let work = b.impacts()[0].work;
            assert!(
                (work / bound - 1.0).abs() < 1e-3,
                "l = {l}: {work} J against {bound} J"
            );
            let er = work / (63.5 * 9.8 * 0.76);
            assert!((er - share).abs() < 0.01, "l = {l}: {er}");
        }
    }
}
