//! Rod installation: a velocity-controlled push, a pull-back and a hold.

use super::*;

/// Soil resistance met while pushing, N.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PushForce {
    pub max: f64,
    /// Mean over the last quarter of the push.
    pub final_mean: f64,
    /// Tip depth where the resistance reached the push capacity, if it did (refusal), m.
    pub refusal_depth: Option<f64>,
    /// Largest contact overlap / smaller radius during the push and pull-back: how close
    /// the installation came to its cap (`install.overlap_cap`, else `numerics.overlap_cap`).
    pub max_overlap: f64,
}

/// Install the rod: push at `install.speed` until the tip is `install.depth` below the top
/// wall, pull back `install.pullback`, hold and let the packing equilibrate. The world
/// must already have the rod, tip just above the top wall.
pub fn install(
    w: &mut World,
    ch: &ChamberWalls,
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<PushForce, Stop> {
    settled(w, |w| install_steps(w, ch, p, mon))
}

fn install_steps(
    w: &mut World,
    ch: &ChamberWalls,
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<PushForce, Stop> {
    let Some(inst) = &p.install else {
        return Ok(PushForce::default());
    };
    w.set_unbalanced_on_request(true);
    // A push that met the overlap cap (the world's state says so): name the field that
    // sets it here.
    let in_install = |w: &World, e: Stop| match e {
        Stop::Failed(m) if w.overlap_ratio > w.params.overlap_cap => Stop::Failed(format!(
            "{m} (installing: the cap is install.overlap_cap, else numerics.overlap_cap)"
        )),
        other => other,
    };
    let mut push = PushForce::default();
    let (mut sum, mut count) = (0.0, 0u64);
    // The cap seating runs under, handed back after the hold.
    let blow_cap = w.params.overlap_cap;
    if let Some(stage) = StageSettings::of(p, Stage::Installation) {
        stage.enter(w, ch);
    }
    let total = inst.depth + inst.pullback;
    let rod_tip = |w: &World| w.rod.as_ref().map_or(0.0, |r| r.tip_z);
    let start = rod_tip(w);
    let limit = p.push_limit();
    set_drive(w, RodDrive::Velocity(-inst.speed));
    // A log line per centimetre of depth: where the tip load builds up.
    let (mut next_cm, mut cm_overlap, mut cm_force) = (1u32, 0.0f64, 0.0f64);
    loop {
        step(w, ch).map_err(|e| in_install(w, e))?;
        let depth = ch.z_top(w) - rod_tip(w);
        let soil = w.rod.as_ref().map_or(0.0, |r| r.soil_force);
        cm_overlap = cm_overlap.max(w.overlap_ratio);
        cm_force = cm_force.max(soil);
        if depth >= 0.01 * f64::from(next_cm) {
            mon.log(format!(
                "push: tip {next_cm} cm deep, resistance up to {:.1} kN, largest overlap {:.3} R",
                cm_force / 1e3,
                cm_overlap
            ));
            (next_cm, cm_overlap, cm_force) = (next_cm + 1, 0.0, 0.0);
        }
        let frac = ((start - rod_tip(w)) / (start - ch.z_top(w) + total)).clamp(0.0, 1.0);
        if !tick(mon, w, ch, Phase::Install, 0.8 * frac) {
            return Err(Stop::Cancelled);
        }
        push.max = push.max.max(soil);
        push.max_overlap = push.max_overlap.max(w.overlap_ratio);
        if depth >= 0.75 * inst.depth {
            sum += soil;
            count += 1;
        }
        // Refusal: the resistance reached the push capacity. (A refusal on a contact's
        // overlap nearing the cap was tried: the full-scale μ = 0.28 push reaches 0.09 R at
        // the rim transiently, so it stopped normal installations at 7 cm.)
        if soil >= limit {
            push.refusal_depth = Some(depth);
            break;
        }
        if depth >= inst.depth {
            break;
        }
    }
    let bottom = rod_tip(w);
    set_drive(w, RodDrive::Velocity(inst.speed));
    while rod_tip(w) - bottom < inst.pullback {
        step(w, ch).map_err(|e| in_install(w, e))?;
        push.max_overlap = push.max_overlap.max(w.overlap_ratio);
        if !tick(mon, w, ch, Phase::Install, 0.8) {
            return Err(Stop::Cancelled);
        }
    }
    push.final_mean = sum / count.max(1) as f64;
    set_drive(w, RodDrive::Velocity(0.0));
    hold_stress(
        w,
        ch,
        p,
        mon,
        Phase::Install,
        p.specimen.confinement,
        p.specimen.unbalanced_ratio,
        p.specimen.stress_tolerance,
    )
    .map_err(|e| in_install(w, e))?;
    // Seating runs under the general cap: a contact the pull-back and hold did not relax
    // below it would stop seating, so say so here, where it was made.
    w.params.overlap_cap = blow_cap;
    if w.overlap_ratio > blow_cap {
        return Err(Stop::Failed(format!(
            "after the pull-back and hold a contact still overlaps {:.3} of the smaller radius, above numerics.overlap_cap {blow_cap} that seating runs under (install.overlap_cap {} allowed it while pushing)",
            w.overlap_ratio,
            inst.overlap_cap.unwrap_or(blow_cap)
        )));
    }
    Ok(push)
}
