//! The Fairhurst driving force of model.md §6 (Table 3): a train of compression pulses of
//! length 2L/c, each (1−r)/(1+r) of the previous, cut at t_max = 2l/c.

/// What the force history needs of the hammer and the rod steel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HammerParams {
    /// Drop height h, m.
    pub drop: f64,
    /// Hammer length L, m.
    pub length: f64,
    /// Hammer area A_h, m².
    pub area: f64,
    /// Young's modulus E of the steel, Pa.
    pub modulus: f64,
    /// Wave speed c, m/s.
    pub wave_speed: f64,
}

/// The force history of one blow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fairhurst {
    /// Peak force F_max, N.
    pub f_max: f64,
    /// Pulse length 2L/c, s.
    pub pulse: f64,
    /// Pulse ratio (1−r)/(1+r).
    pub ratio: f64,
    /// Cut-off t_max = 2l/c, s.
    pub t_max: f64,
}

impl Fairhurst {
    /// F_max = η_d·a·√(2ghEρ_r)/(1 + a/A_h).
    pub fn new(
        hammer: &HammerParams,
        eta_d: f64,
        rod_area: f64,
        rod_density: f64,
        rod_length: f64,
        g: f64,
    ) -> Self {
        let r = rod_area / hammer.area;
        let f_max =
            eta_d * rod_area * (2.0 * g * hammer.drop * hammer.modulus * rod_density).sqrt()
                / (1.0 + r);
        Fairhurst {
            f_max,
            pulse: 2.0 * hammer.length / hammer.wave_speed,
            ratio: (1.0 - r) / (1.0 + r),
            t_max: 2.0 * rod_length / hammer.wave_speed,
        }
    }

    /// F_drv(t), N (downwards). Zero before 0 and from t_max on.
    pub fn force(&self, t: f64) -> f64 {
        if !(0.0..self.t_max).contains(&t) {
            return 0.0;
        }
        let n = (t / self.pulse).floor();
        self.f_max * self.ratio.powf(n)
    }

    /// ∫_{t0}^{t1} F_drv dt exactly (the force is piecewise constant), N·s.
    pub fn impulse(&self, t0: f64, t1: f64) -> f64 {
        let a = t0.max(0.0);
        let b = t1.min(self.t_max);
        if b <= a {
            return 0.0;
        }
        // Sum over the pulses that [a, b) touches.
        let mut total = 0.0;
        let mut k = (a / self.pulse).floor();
        loop {
            let lo = (k * self.pulse).max(a);
            let hi = ((k + 1.0) * self.pulse).min(b);
            if hi > lo {
                total += self.f_max * self.ratio.powf(k) * (hi - lo);
            }
            if (k + 1.0) * self.pulse >= b {
                break;
            }
            k += 1.0;
        }
        total
    }

    /// Mean force over [t0, t1], N (the exact impulse divided by the interval).
    pub fn mean(&self, t0: f64, t1: f64) -> f64 {
        if t1 > t0 {
            self.impulse(t0, t1) / (t1 - t0)
        } else {
            self.force(t0)
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn table3(eta: f64, l: f64) -> Fairhurst {
        // Table 3.
        let hammer = HammerParams {
            drop: 0.76,
            length: 0.97,
            area: 0.008,
            modulus: 200e9,
            wave_speed: 4984.0,
        };
        Fairhurst::new(&hammer, eta, 0.002, 8050.0, l, 9.8)
    }

    #[test]
    fn f_max_is_247_8_kn() {
        // The formula gives 247.8 kN; the paper prints 251 kN.
        let f = table3(1.0, 10.0);
        assert!((f.f_max - 247.8e3).abs() < 100.0, "{}", f.f_max);
    }

    #[test]
    fn pulses_decay_by_0_6() {
        let f = table3(1.0, 10.0);
        assert!((f.pulse - 0.389e-3).abs() < 1e-6);
        for n in 1..=10u32 {
            let mid = (n as f64 - 0.5) * f.pulse;
            if mid >= f.t_max {
                assert_eq!(f.force(mid), 0.0);
                continue;
            }
            let expect = f.f_max * 0.6f64.powi(n as i32 - 1);
            assert!((f.force(mid) / expect - 1.0).abs() < 1e-12, "pulse {n}");
        }
        assert_eq!(f.force(f.t_max), 0.0);
        assert_eq!(f.force(f.t_max + 1e-3), 0.0);
    }

    #[test]
    fn t_max_for_rod_lengths() {
        for (l, ms) in [
            (3.0, 1.204),
            (5.0, 2.006),
            (8.0, 3.210),
            (10.0, 4.013),
            (12.0, 4.815),
        ] {
            let t = table3(1.0, l).t_max * 1e3;
            assert!((t - ms).abs() < 1e-3, "l = {l}: {t} ms");
        }
    }

    #[test]
    fn impulse_is_exact_sum_of_pulses() {
        let f = table3(1.0, 10.0);
        let mut expect = 0.0;
        let mut t = 0.0;
        let mut k = 0;
        while t < f.t_max {
            let end = (t + f.pulse).min(f.t_max);
            expect += f.f_max * 0.6f64.powi(k) * (end - t);
            t += f.pulse;
            k += 1;
        }
        let got = f.impulse(-1.0, 1.0);
        assert!((got / expect - 1.0).abs() < 1e-12);
        // Pieces add up to the whole.
        let mut sum = 0.0;
        let dt = 1.7e-6;
        let mut t = 0.0;
        while t < 5e-3 {
            sum += f.impulse(t, t + dt);
            t += dt;
        }
        assert!((sum / expect - 1.0).abs() < 1e-9);
    }
}
