//! Specimen preparation: radius expansion, compression to the initial stress, friction reset,
//! ramp to the confinement and equilibrium.

use super::*;

/// Prepare the specimen: expansion at fixed walls and reduced friction, compression to
/// the initial stress, friction reset, ramp to the confinement and equilibrium.
pub fn prepare(
    w: &mut World,
    ch: &ChamberWalls,
    final_radii: &[f64],
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<(), Stop> {
    settled(w, |w| prepare_steps(w, ch, final_radii, p, mon))
}

fn prepare_steps(
    w: &mut World,
    ch: &ChamberWalls,
    final_radii: &[f64],
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<(), Stop> {
    let sp = &p.specimen;
    // The stages read the unbalanced-force ratio every CHECK_EVERY steps only.
    w.set_unbalanced_on_request(true);
    if let Some(stage) = StageSettings::of(p, Stage::Preparation) {
        stage.enter(w, ch);
    }
    w.law.friction = sp.prep_friction;
    let expand_steps = expand(w, ch, final_radii, p, mon)?;
    settle_expanded(w, ch, p, mon, expand_steps)?;
    mon.log(format!(
        "expanded over {expand_steps} steps to porosity {:.4}, stresses {:?} Pa",
        ch.porosity(w),
        ch.stresses(w).map(|s| s.round())
    ));
    // 2. Isotropic compression to the initial stress at the reduced friction.
    // A frictionless packing at a few kPa keeps creeping; its balance is checked at the end
    // of the confinement stage, with the calibrated friction.
    hold_stress(
        w,
        ch,
        p,
        mon,
        Phase::Compress,
        sp.initial_stress,
        f64::INFINITY,
        0.1,
    )?;
    mon.log(format!(
        "compressed to {:.0} Pa, porosity {:.4}",
        sp.initial_stress,
        ch.porosity(w)
    ));
    // 3. Friction reset, stress ramp, equilibrium.
    w.law.friction = p.sand.friction;
    ramp_confinement(w, ch, p, mon)?;
    hold_stress(
        w,
        ch,
        p,
        mon,
        Phase::Confine,
        sp.confinement,
        sp.unbalanced_ratio,
        sp.stress_tolerance,
    )?;
    Ok(())
}

/// Radius expansion at fixed walls (the first stage). Growth slows as the wall stress
/// approaches a limit (the confinement, at least 4× the initial stress) and pauses above
/// it, so the packing rearranges instead of being crushed; a target the packing cannot
/// reach at this friction jams it, and is reported rather than forced. Returns the
/// expansion's step count.
fn expand(
    w: &mut World,
    ch: &ChamberWalls,
    final_radii: &[f64],
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<u64, Stop> {
    let sp = &p.specimen;
    let mut expand_steps = (p.numerics.max_stage_steps / 20).clamp(2000, 40_000);
    let limit = (4.0 * sp.initial_stress).max(sp.confinement).max(1e3);
    // Keep the largest radius growing no faster than EXPAND_SPEED: a stiffer material or a
    // smaller r_min shrinks Δt, and a fixed step count would then expand faster in sim time
    // than the packing can relax (contacts overrun the overlap cap).
    const EXPAND_SPEED: f64 = 0.1;
    // `final_radii` and `start` are by particle id; the world's slots are renumbered at
    // every rebuild (spatial sort), so every use maps a slot through `World::ids`.
    let mut start = vec![0.0; w.len()];
    for (slot, &id) in w.ids().iter().enumerate() {
        start[id as usize] = w.radii[slot];
    }
    let growth = final_radii
        .iter()
        .zip(&start)
        .map(|(r1, r0)| r1 - r0)
        .fold(0.0, f64::max);
    if w.dt > 0.0 && growth > 0.0 {
        let by_rate = (growth / (EXPAND_SPEED * w.dt)).ceil() as u64;
        expand_steps = expand_steps.max(by_rate.min(p.numerics.max_stage_steps));
    }
    let mut s = 0.0f64;
    let mut k = 0u64;
    while s < 1.0 {
        let mean = ch.stresses(w).iter().sum::<f64>() / 3.0;
        let rate = (1.0 - mean / limit).clamp(0.0, 1.0);
        s = (s + rate / expand_steps as f64).min(1.0);
        let (radii, ids) = w.radii_and_ids_mut();
        for (r, &id) in radii.iter_mut().zip(ids) {
            let (r0, r1) = (start[id as usize], final_radii[id as usize]);
            *r = r0 + (r1 - r0) * s;
        }
        step(w, ch)?;
        if !tick(mon, w, ch, Phase::Expand, s * 0.5) {
            return Err(Stop::Cancelled);
        }
        k += 1;
        if k > p.numerics.max_stage_steps {
            let solid: f64 = w
                .radii
                .iter()
                .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
                .sum();
            return Err(Stop::Failed(format!(
                "specimen.porosity {} is not reachable at specimen.prep_friction {}: the packing jammed at porosity {:.4} (radius factor {:.4}, wall stress {:.0} Pa) within numerics.max_stage_steps = {}; raise specimen.porosity",
                sp.porosity,
                sp.prep_friction,
                1.0 - solid / ch.volume(w),
                start[0] / final_radii[0] + (1.0 - start[0] / final_radii[0]) * s,
                mean,
                p.numerics.max_stage_steps
            )));
        }
    }
    let (radii, ids) = w.radii_and_ids_mut();
    for (r, &id) in radii.iter_mut().zip(ids) {
        *r = final_radii[id as usize];
    }
    Ok(expand_steps)
}

/// Let the expanded packing settle a little (up to `budget` steps); a loose (unjammed) one
/// has nothing to settle and goes on to the compression.
fn settle_expanded(
    w: &mut World,
    ch: &ChamberWalls,
    p: &Preset,
    mon: &mut dyn Monitor,
    budget: u64,
) -> Result<(), Stop> {
    let mut settled = Settled { streak: 0 };
    for k in 0..budget {
        if k % CHECK_EVERY == 0 {
            w.measure_unbalanced_next_step();
        }
        step(w, ch)?;
        if !tick(
            mon,
            w,
            ch,
            Phase::Expand,
            0.5 + 0.5 * (k as f64 / budget as f64),
        ) {
            return Err(Stop::Cancelled);
        }
        if k % CHECK_EVERY == 0 && settled.update(w.unbalanced < p.specimen.unbalanced_ratio) {
            break;
        }
    }
    Ok(())
}

/// The servo walls' target ramped from the initial stress to the confinement.
fn ramp_confinement(
    w: &mut World,
    ch: &ChamberWalls,
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<(), Stop> {
    let sp = &p.specimen;
    let ramp = (p.numerics.max_stage_steps / 20).clamp(2000, 40_000);
    ch.set_servo(w, Some(sp.initial_stress));
    for k in 0..ramp {
        let s = (k + 1) as f64 / ramp as f64;
        let target = sp.initial_stress + (sp.confinement - sp.initial_stress) * s;
        for i in [ch.bottom, ch.top, ch.lateral] {
            if let Some(servo) = &mut w.walls[i].servo {
                servo.target = target;
            }
        }
        step(w, ch)?;
        if !tick(mon, w, ch, Phase::Confine, 0.5 * s) {
            return Err(Stop::Cancelled);
        }
    }
    Ok(())
}
