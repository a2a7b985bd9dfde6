//! Unit tests of the contact law (mixing, the Hertz form, the Coulomb cap, the shear
//! history variants) and of the pair kernels' bits (SIMD against portable, listed against
//! sifted, forces summed in pair order).

use super::*;

/// The bit patterns of vectors, for exact comparisons.
fn bits(v: &[DVec3]) -> Vec<u64> {
    v.iter()
        .flat_map(|x| x.to_array().map(f64::to_bits))
        .collect()
}

/// Positions, velocities, radii, pairs, shear histories, angular velocities.
type Bed = (
    Vec<DVec3>,
    Vec<DVec3>,
    Vec<f64>,
    Vec<(u32, u32)>,
    Vec<DVec3>,
    Vec<DVec3>,
);

/// A random bed of pairs, a third of them touching, with shear histories large enough
/// that some contacts slide and small enough that others stick, and normals that
/// turned both a little and a lot since the last step.
fn random_pairs(n_pairs: usize, seed: u64) -> Bed {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut pos, mut vel, mut rad, mut pairs, mut shear, mut omega) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let v3 = |rng: &mut rand_chacha::ChaCha8Rng, s: f64| {
        DVec3::new(
            rng.random_range(-s..s),
            rng.random_range(-s..s),
            rng.random_range(-s..s),
        )
    };
    for k in 0..n_pairs {
        let (ri, rj) = (rng.random_range(0.005..0.01), rng.random_range(0.005..0.01));
        let dir = v3(&mut rng, 1.0).normalize_or(DVec3::Z);
        // Gap from 20 % overlap to 20 % of the reach apart.
        let dist = (ri + rj) * rng.random_range(0.8..1.2);
        let pi = v3(&mut rng, 1.0);
        pos.extend([pi, pi + dir * dist]);
        vel.extend([v3(&mut rng, 1.0), v3(&mut rng, 1.0)]);
        omega.extend([v3(&mut rng, 100.0), v3(&mut rng, 100.0)]);
        rad.extend([ri, rj]);
        pairs.push((2 * k as u32, 2 * k as u32 + 1));
        // Shear history mostly in the contact plane (small turn), sometimes not.
        // Magnitudes from 1 N to 100 kN: some contacts stick, some slide.
        let scale = 10f64.powf(rng.random_range(0.0..5.0));
        let t = v3(&mut rng, scale);
        let tilt = if rng.random_bool(0.2) { 0.5 } else { 1e-4 };
        shear.push(if rng.random_bool(0.1) {
            // −0 too: the kernels must clear its sign bit as they clear any history.
            DVec3::splat(if k % 2 == 0 { 0.0 } else { -0.0 })
        } else {
            t - t.dot(dir) * dir * (1.0 - tilt)
        });
    }
    (pos, vel, rad, pairs, shear, omega)
}

/// The listed kernels (AVX2 where the CPU has it, and the portable one) on a list of
/// every touching pair and half of the others give `pair_chunk`'s bits, once the
/// unlisted pairs' slots are clear (as the near list keeps them).
#[test]
fn listed_kernels_give_the_bits_of_sifting_every_pair() {
    let law = ContactLaw::new(mix(9e9, 0.2, 9e9, 0.2).unwrap(), 0.28);
    for ledger in [false, true] {
        let (pos, vel, rad, pairs, shear0, _) = random_pairs(1001, 11);
        let n = pairs.len();
        let rs: Vec<f64> = pairs
            .iter()
            .map(|&(i, j)| (2.0 * r_bar(rad[i as usize], rad[j as usize])).sqrt())
            .collect();
        let touching = |k: usize| {
            let (i, j) = (pairs[k].0 as usize, pairs[k].1 as usize);
            (pos[j] - pos[i]).length() < rad[i] + rad[j]
        };
        let list: Vec<u32> = (0..n)
            .filter(|&k| touching(k) || k % 2 == 0)
            .map(|k| k as u32)
            .collect();
        assert!(list.len() < n && list.iter().any(|&k| !touching(k as usize)));
        let b = Bodies {
            pos: &pos,
            vel: &vel,
            rad: &rad,
            omega: &[],
        };
        let run = |which: usize| {
            let mut sh = shear0.clone();
            if which > 0 {
                for (k, x) in sh.iter_mut().enumerate() {
                    if !list.contains(&(k as u32)) {
                        *x = DVec3::ZERO;
                    }
                }
            }
            let (mut f, mut sl) = (vec![DVec3::ZERO; n], vec![0.0; n]);
            let s = PairSlots {
                strain: true,
                force_sum: true,
                ..PairSlots::new(&pairs, &rs, &mut sh, &mut f, &mut sl)
            };
            let st = match which {
                0 => pair_chunk(&law, 1e-5, b, s, ledger),
                1 => pair_chunk_listed(&law, 1e-5, b, s, &list, ledger),
                _ => listed_generic(&law, 1e-5, b, s, &list, ledger),
            };
            let stats = [st.k_max, st.sum_force, st.strain, st.overlap_ratio].map(f64::to_bits);
            (
                bits(&sh),
                bits(&f),
                sl.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                stats,
                st.contacts,
                st.worst,
            )
        };
        let sifted = run(0);
        assert!(sifted.4 > 100, "{} contacts", sifted.4);
        assert_eq!(run(1), sifted, "listed, ledger {ledger}");
        assert_eq!(run(2), sifted, "listed portable, ledger {ledger}");
    }
}

#[test]
fn kernels_add_forces_into_the_sums_in_pair_order() {
    use rand::{Rng, SeedableRng};
    let law = ContactLaw::new(mix(9e9, 0.2, 9e9, 0.2).unwrap(), 0.28);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    // A jittered 7×7×7 lattice at about touching: up to six contacts a particle, so
    // each sum has several terms and their order shows in the bits, and listed pairs
    // that do not touch among them.
    let (mut pos, mut vel, mut rad) = (vec![], vec![], vec![]);
    for k in 0..343 {
        let c = DVec3::new((k % 7) as f64, (k / 7 % 7) as f64, (k / 49) as f64);
        let jitter = DVec3::new(rng.random(), rng.random(), rng.random()) - 0.5;
        pos.push(c * 0.0199 + jitter * 0.0004);
        vel.push(DVec3::new(rng.random(), rng.random(), rng.random()) - 0.5);
        rad.push(0.01);
    }
    let pairs = crate::sim::neighbors::brute_force(&pos, &rad, 0.002);
    let n = pairs.len();
    let rs: Vec<f64> = pairs
        .iter()
        .map(|&(i, j)| (2.0 * r_bar(rad[i as usize], rad[j as usize])).sqrt())
        .collect();
    let b = Bodies {
        pos: &pos,
        vel: &vel,
        rad: &rad,
        omega: &[],
    };
    let start: Vec<DVec3> = (0..pos.len())
        .map(|_| DVec3::new(rng.random(), rng.random(), rng.random()) * 100.0)
        .collect();
    // The first pairs play the ones whose i is in an earlier chunk: j's sum only.
    let ext_in = 40;
    let run = |which: usize, sums: bool| {
        // Stale forces from an earlier step: the kept ones must be overwritten.
        let (mut sh, mut f, mut sl) = (
            vec![DVec3::ZERO; n],
            vec![DVec3::splat(3.0); n],
            vec![0.0; n],
        );
        let mut acc = start.clone();
        let list: Vec<u32> = (0..n as u32).collect();
        let s = PairSlots {
            sums: sums.then(|| Sums {
                acc: &mut acc,
                p0: 0,
                ext_in,
            }),
            ..PairSlots::new(&pairs, &rs, &mut sh, &mut f, &mut sl)
        };
        let st = match which {
            0 => pair_chunk_generic(&law, 1e-6, b, s, false),
            1 => pair_chunk(&law, 1e-6, b, s, false),
            _ => pair_chunk_listed(&law, 1e-6, b, s, &list, false),
        };
        (st.contacts, f, acc)
    };
    let (contacts, forces, _) = run(0, false);
    assert!(
        contacts > pos.len() && contacts < n * 4 / 5,
        "{contacts} of {n}"
    );
    let apart = forces[..ext_in]
        .iter()
        .filter(|f| **f == DVec3::ZERO)
        .count();
    assert!(apart > 5, "{apart} kept pairs apart");
    // What a serial pass over the pairs in order would sum.
    let mut want = start.clone();
    for (k, &(i, j)) in pairs.iter().enumerate() {
        want[j as usize] -= forces[k];
        if k >= ext_in {
            want[i as usize] += forces[k];
        }
    }
    for which in 0..3 {
        let (_, f, acc) = run(which, true);
        assert_eq!(bits(&acc), bits(&want), "kernel {which}");
        assert_eq!(
            bits(&f[..ext_in]),
            bits(&forces[..ext_in]),
            "kept forces, kernel {which}"
        );
    }
}

#[test]
fn simd_and_portable_kernels_give_the_same_bits() {
    let model = ContactLaw::new(mix(9e9, 0.2, 9e9, 0.2).unwrap(), 0.28);
    let variants = [
        (Kept::Force, Turn::Project),
        (Kept::Displacement, Turn::Rotate),
        (Kept::Displacement, Turn::Project),
    ]
    .map(|(kept, turn)| ContactLaw {
        shear: ShearHistory { kept, turn },
        ..model
    });
    let cases = [(false, false), (true, false), (false, true)].map(|c| (model, c));
    let controls = variants.map(|law| (law, (true, false)));
    for (law, (ledger, rot)) in cases.into_iter().chain(controls) {
        let (pos, vel, rad, pairs, shear0, omega) = random_pairs(1001, 7);
        let n = pairs.len();
        let rs: Vec<f64> = pairs
            .iter()
            .map(|&(i, j)| (2.0 * r_bar(rad[i as usize], rad[j as usize])).sqrt())
            .collect();
        let omega = if rot { omega } else { vec![] };
        let run = |portable: bool| {
            let (mut sh, mut f, mut sl) = (shear0.clone(), vec![DVec3::ZERO; n], vec![0.0; n]);
            let mut tq = if rot { vec![DVec3::ZERO; n] } else { vec![] };
            let b = Bodies {
                pos: &pos,
                vel: &vel,
                rad: &rad,
                omega: &omega,
            };
            let s = PairSlots {
                torque: &mut tq,
                strain: true,
                force_sum: true,
                ..PairSlots::new(&pairs, &rs, &mut sh, &mut f, &mut sl)
            };
            let st = if portable {
                pair_chunk_generic(&law, 1e-5, b, s, ledger)
            } else {
                pair_chunk(&law, 1e-5, b, s, ledger)
            };
            (st, sh, f, sl, tq)
        };
        let (a, b) = (run(true), run(false));
        assert_eq!(bits(&a.1), bits(&b.1), "shear, ledger {ledger} rot {rot}");
        assert_eq!(bits(&a.2), bits(&b.2), "force");
        assert_eq!(bits(&a.4), bits(&b.4), "torque");
        assert_eq!(
            a.3.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            b.3.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "slip"
        );
        assert_eq!(a.0.contacts, b.0.contacts);
        assert_eq!(a.0.worst, b.0.worst);
        assert_eq!(a.0.k_max.to_bits(), b.0.k_max.to_bits());
        assert_eq!(a.0.sum_force.to_bits(), b.0.sum_force.to_bits());
        assert_eq!(a.0.overlap_ratio.to_bits(), b.0.overlap_ratio.to_bits());
        assert_eq!(a.0.strain.to_bits(), b.0.strain.to_bits());
        if law.shear.kept == Kept::Displacement {
            // The kernels' energy takes the force at hand; contact_strain rebuilds it from
            // the kept displacement, equal to rounding.
            continue;
        }
        // The kernel's strain energy is strain_energy's, summed over the contacts.
        let mut e = 0.0;
        for (k, &(i, j)) in pairs.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            let delta = rad[i] + rad[j] - (pos[j] - pos[i]).length();
            if delta > 0.0 {
                e += contact_strain(&law, law.c_n * rs[k], delta, a.1[k]);
            }
        }
        assert_eq!(a.0.strain.to_bits(), e.to_bits(), "{} {e}", a.0.strain);
        // The bed exercises every branch: touching and not, sliding and sticking.
        assert!(
            a.0.contacts > n / 3 && a.0.contacts < 2 * n / 3,
            "{}",
            a.0.contacts
        );
        if ledger {
            let sliding = a.3.iter().filter(|&&x| x != 0.0).count();
            assert!(sliding > 10 && sliding < a.0.contacts - 10, "{sliding}");
        }
    }
}

#[test]
fn mixing_same_material_is_identity() {
    let m = mix(9e9, 0.2, 9e9, 0.2).unwrap();
    assert!((m.shear_modulus - 9e9).abs() < 1e-3);
    assert!((m.poisson - 0.2).abs() < 1e-12);
}

#[test]
fn mixing_sand_rod_matches_hand_computation() {
    // Hand computation of model.md §2 for sand (9 GPa, 0.2) and rod (77 GPa, 0.3):
    // e_s = 1/(0.8/18e9 + 0.7/154e9) = 2.04124e10
    // g_s = 1/(1.8/9e9 + 1.7/77e9)   = 4.50292e9
    // ν   = (4 g_s − e_s)/(2 g_s − e_s) = (1.80117e10 − 2.04124e10)/(9.00585e9 − 2.04124e10)
    //     = 0.210465;  G = 2 g_s (2 − ν) = 1.61163e10
    let m = mix(9e9, 0.2, 77e9, 0.3).unwrap();
    let e_s: f64 = 1.0 / (0.8 / 18e9 + 0.7 / 154e9);
    let g_s: f64 = 1.0 / (1.8 / 9e9 + 1.7 / 77e9);
    assert!((e_s / 2.04124e10 - 1.0).abs() < 1e-5);
    assert!((g_s / 4.50292e9 - 1.0).abs() < 1e-5);
    assert!((m.poisson - 0.210465).abs() < 1e-5, "{}", m.poisson);
    assert!(
        (m.shear_modulus / 1.61163e10 - 1.0).abs() < 1e-4,
        "{}",
        m.shear_modulus
    );
}

#[test]
fn mixing_refuses_impossible_poisson() {
    // The mix of valid materials stays valid; two impossible ones (ν = 0.6) mix to
    // ν = 0.6, which is refused (the presets refuse ν ≥ 0.5 before this).
    assert!(mix(9e9, 0.2, 77e9, 0.49).is_ok());
    let nu = mix(9e9, 0.6, 77e9, 0.6).unwrap_err();
    assert!((nu - 0.6).abs() < 1e-12, "{nu}");
}

#[test]
fn hertz_form_equals_e_star_form() {
    // h_n δ^1.5 = (4/3) E* √R* δ^1.5 for two equal spheres.
    let (g, nu, r): (f64, f64, f64) = (9e9, 0.2, 0.008);
    let law = ContactLaw::new(mix(g, nu, g, nu).unwrap(), 0.0);
    let e = 2.0 * g * (1.0 + nu);
    let e_star = e / (2.0 * (1.0 - nu * nu));
    let r_star = r / 2.0;
    let expect = 4.0 / 3.0 * e_star * r_star.sqrt();
    assert!((law.h_n(r, r) / expect - 1.0).abs() < 1e-12);
}

#[test]
fn coulomb_cap_holds_and_slip_is_positive() {
    let law = ContactLaw::new(mix(9e9, 0.2, 9e9, 0.2).unwrap(), 0.3);
    let h = law.h_n(0.01, 0.01);
    let mut shear = DVec3::ZERO;
    let n = DVec3::Z;
    let mut total_slip = 0.0;
    for _ in 0..1000 {
        let out = evaluate(
            &law,
            h,
            1e-5,
            n,
            DVec3::new(1.0, 0.0, 0.0),
            &mut shear,
            1e-6,
        );
        assert!(shear.length() <= 0.3 * out.f_n * (1.0 + 1e-12));
        total_slip += out.slip;
    }
    assert!(total_slip > 0.0);
}

#[test]
fn total_shear_form_takes_the_current_stiffness() {
    // Sticking contact, steady tangential sliding speed, the overlap growing: the
    // incremental form sums k_s(δ)·Δξ, the total form gives k_s(δ_now)·ξ, larger by
    // ∫√δ' dξ over √δ·ξ, i.e. 3/2 for δ ∝ ξ from zero.
    let model = ContactLaw::new(mix(9e9, 0.2, 9e9, 0.2).unwrap(), 1e3);
    let total = ContactLaw {
        shear: ShearHistory {
            kept: Kept::Displacement,
            turn: Turn::Project,
        },
        ..model
    };
    let h = model.h_n(0.01, 0.01);
    let (dt, v, steps) = (1e-7, 1e-3, 20_000);
    let (mut a, mut b) = (DVec3::ZERO, DVec3::ZERO);
    let (mut fa, mut fb) = (0.0, 0.0);
    for s in 1..=steps {
        let delta = 1e-9 * s as f64;
        let vt = DVec3::new(v, 0.0, 0.0);
        fa = evaluate(&model, h, delta, DVec3::Z, vt, &mut a, dt).force.x;
        fb = evaluate(&total, h, delta, DVec3::Z, vt, &mut b, dt).force.x;
    }
    let delta = 1e-9 * steps as f64;
    let k_s = model.shear_ratio * 1.5 * h * delta.sqrt();
    let xi = v * dt * steps as f64;
    assert!((fb / (-k_s * xi) - 1.0).abs() < 1e-9, "{fb}");
    assert!((fb / fa - 1.5).abs() < 1e-3, "{}", fb / fa);
}

/// A linear spring-dashpot normal law, F_n = k·δ + c·δ̇: the law the model does not use,
/// added as one `NormalLaw` to show a law is one type.
struct LinearDashpot {
    k: f64,
    c: f64,
}

impl law::NormalLaw for LinearDashpot {
    fn normal<V: lane::Lane>(&self, _h: V, delta: V, closing: impl FnOnce() -> V) -> (V, V) {
        (
            V::splat(self.k) * delta + V::splat(self.c) * closing(),
            V::splat(self.k),
        )
    }
}

#[test]
fn a_linear_spring_dashpot_through_the_shared_law_gives_its_closed_form_restitution() {
    // Two equal spheres head on: a damped oscillator of the reduced mass m/2 while they
    // touch, so e = exp(−ζπ/√(1 − ζ²)) and the contact lasts π/ω_d.
    let (m, k, zeta): (f64, f64, f64) = (1.0, 1e5, 0.2);
    let mr = m / 2.0;
    let c = 2.0 * zeta * (k * mr).sqrt();
    let w_d = (k / mr).sqrt() * (1.0 - zeta * zeta).sqrt();
    let law_ = ContactLaw::new(mix(9e9, 0.2, 9e9, 0.2).unwrap(), 0.0);
    let normal = LinearDashpot { k, c };
    let dt = std::f64::consts::PI / w_d / 20_000.0;
    // B − A along x: the gap, and B's speed relative to A.
    let (mut gap, mut v) = (1e-4, -1.0);
    let (mut t_in, mut t) = (None, 0.0);
    loop {
        let delta = -gap;
        let mut f = 0.0;
        if delta > 0.0 {
            t_in.get_or_insert(t);
            let out = law::apply_law::<f64, _, _, false, false>(
                &normal,
                &law::Mindlin::of(&law_),
                dt,
                [1.0, 0.0, 0.0],
                delta,
                0.0,
                [v, 0.0, 0.0],
                [0.0; 3],
                true,
            );
            f = out.force([1.0, 0.0, 0.0])[0];
        } else if t_in.is_some() {
            break;
        }
        // Semi-implicit Euler on the relative motion: B gets +f, A gets −f.
        v += f / mr * dt;
        gap += v * dt;
        t += dt;
    }
    let e_closed = (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
    assert!(
        (v - e_closed).abs() < 2e-4,
        "e = {v}, closed form {e_closed}"
    );
    let lasted = t - t_in.unwrap();
    let closed = std::f64::consts::PI / w_d;
    assert!(
        (lasted / closed - 1.0).abs() < 2e-4,
        "{lasted} against {closed}"
    );
}
