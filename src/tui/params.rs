//! The editable parameters: how each is shown, stepped and validated. Every change goes
//! through `Preset::with_override`, so the editor enforces exactly the preset's limits.

use super::engine::Recording;
use crate::model::preset::{Preset, PresetError};
use crate::protocol::measures::DrivingModel;
use std::path::PathBuf;

/// One editable parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    EtaD,
    RodLength,
    Confinement,
    BlowCount,
    Seed,
    Driving,
    Recording,
}

impl Param {
    pub const ALL: [Param; 7] = [
        Param::EtaD,
        Param::RodLength,
        Param::Confinement,
        Param::BlowCount,
        Param::Seed,
        Param::Driving,
        Param::Recording,
    ];

    pub fn label(self) -> &'static str {
        match self {
            Param::EtaD => "η_d dynamic efficiency",
            Param::RodLength => "l rod length",
            Param::Confinement => "σ confinement",
            Param::BlowCount => "blows",
            Param::Seed => "seed",
            Param::Driving => "driving model",
            Param::Recording => "recording",
        }
    }

    /// Dotted preset key (empty for the recording, which is not part of the preset).
    pub fn key(self) -> &'static str {
        match self {
            Param::EtaD => "blow.eta_d",
            Param::RodLength => "rod.length",
            Param::Confinement => "specimen.confinement",
            Param::BlowCount => "blow.count",
            Param::Seed => "seed",
            Param::Driving => "driving.model",
            Param::Recording => "",
        }
    }

    /// Unit the user types and reads.
    pub fn unit(self) -> &'static str {
        match self {
            Param::RodLength => "m",
            Param::Confinement => "kPa",
            _ => "",
        }
    }

    pub fn limits(self) -> &'static str {
        match self {
            Param::EtaD => "(0, 10)",
            Param::RodLength => "> 0",
            Param::Confinement => "> 0",
            Param::BlowCount => "1…1000",
            Param::Seed => "integer ≥ 0",
            Param::Driving => "fairhurst|wave",
            Param::Recording => "off|FILE.rrd|connect|vtk DIR",
        }
    }

    /// Current value as shown (in display units); "—" if its section is absent.
    pub fn value_text(self, p: &Preset, rec: &Recording) -> String {
        let dash = || "—".to_string();
        match self {
            Param::EtaD => p
                .blow
                .as_ref()
                .map_or_else(dash, |b| format!("{:.3}", b.eta_d)),
            Param::RodLength => p
                .rod
                .as_ref()
                .map_or_else(dash, |r| format!("{:.2}", r.length)),
            Param::Confinement => format!("{:.1}", p.specimen.confinement / 1e3),
            Param::BlowCount => p.blow.as_ref().map_or_else(dash, |b| b.count.to_string()),
            Param::Seed => p.seed.to_string(),
            Param::Driving => p.driving.model.name().into(),
            Param::Recording => rec.label(),
        }
    }

    /// Value in display units, for ←/→ stepping.
    fn number(self, p: &Preset) -> Option<f64> {
        match self {
            Param::EtaD => p.blow.as_ref().map(|b| b.eta_d),
            Param::RodLength => p.rod.as_ref().map(|r| r.length),
            Param::Confinement => Some(p.specimen.confinement / 1e3),
            Param::BlowCount => p.blow.as_ref().map(|b| f64::from(b.count)),
            Param::Seed => Some(p.seed as f64),
            Param::Driving | Param::Recording => None,
        }
    }

    fn step(self) -> f64 {
        match self {
            Param::EtaD => 0.05,
            Param::RodLength => 1.0,
            Param::Confinement => 10.0,
            _ => 1.0,
        }
    }

    fn integer(self) -> bool {
        matches!(self, Param::BlowCount | Param::Seed)
    }
}

/// Result of an edit: the new preset/recording, or the message to show (old value kept).
pub type EditResult = Result<(Preset, Recording), String>;

/// Apply typed text (display units) to `param`.
pub fn apply_text(param: Param, text: &str, p: &Preset, rec: &Recording) -> EditResult {
    let text = text.trim();
    if param == Param::Recording {
        return parse_recording(text).map(|r| (p.clone(), r));
    }
    if param == Param::Driving {
        return set_driving(text, p).map(|p| (p, rec.clone()));
    }
    let x: f64 = text
        .parse()
        .map_err(|_| format!("{} expects a number, got '{text}'", param.key()))?;
    if param.integer() && (x.fract() != 0.0 || x < 0.0) {
        return Err(format!(
            "{} must be a whole number ≥ 0, got '{text}'",
            param.key()
        ));
    }
    set_number(param, x, p).map(|p| (p, rec.clone()))
}

/// Step `param` by `dir` (±1) steps; the recording cycles through its kinds.
pub fn adjust(param: Param, dir: i32, p: &Preset, rec: &Recording) -> EditResult {
    if param == Param::Recording {
        let kinds = [
            Recording::Off,
            Recording::Save(PathBuf::from(format!("results/{}/run.rrd", p.name))),
            Recording::Vtk(PathBuf::from(format!("results/{}/vtk", p.name))),
            Recording::Connect(Recording::DEFAULT_ADDR.into()),
        ];
        let k: i32 = match rec {
            Recording::Off => 0,
            Recording::Save(_) => 1,
            Recording::Vtk(_) => 2,
            Recording::Connect(_) => 3,
        };
        let next = (k + dir).rem_euclid(kinds.len() as i32) as usize;
        return Ok((p.clone(), kinds[next].clone()));
    }
    if param == Param::Driving {
        let next = match p.driving.model {
            DrivingModel::Fairhurst => DrivingModel::Wave,
            DrivingModel::Wave => DrivingModel::Fairhurst,
        };
        return set_driving(next.name(), p).map(|p| (p, rec.clone()));
    }
    let base = param.number(p).unwrap_or(0.0);
    let mut x = base + f64::from(dir) * param.step();
    // Keep stepped decimals clean (0.9500000001 → 0.95).
    x = ((x / param.step()).round() * param.step() * 1e6).round() / 1e6;
    set_number(param, x, p).map(|p| (p, rec.clone()))
}

/// `driving.model` by name: the preset's validation names the models it takes.
fn set_driving(name: &str, p: &Preset) -> Result<Preset, String> {
    p.with_override("driving.model", &format!("\"{name}\""))
        .map_err(|e| describe(&e))
}

fn set_number(param: Param, x: f64, p: &Preset) -> Result<Preset, String> {
    let value = match param {
        Param::Confinement => fmt_f64(x * 1e3),
        Param::BlowCount | Param::Seed => format!("{}", x as i64),
        _ => fmt_f64(x),
    };
    p.with_override(param.key(), &value)
        .map_err(|e| describe(&e))
}

/// A TOML float literal (always with a decimal point, so it is never read as a string).
fn fmt_f64(x: f64) -> String {
    if !x.is_finite() {
        return if x.is_nan() {
            "nan".into()
        } else if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    let s = format!("{x}");
    if s.contains(['.', 'e', 'E']) {
        s
    } else {
        format!("{s}.0")
    }
}

/// Field errors joined on one line (the editor has one line for them).
pub fn describe(e: &PresetError) -> String {
    match e {
        PresetError::Invalid { errors, .. } => errors
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join("; "),
        other => other.to_string(),
    }
}

fn parse_recording(text: &str) -> Result<Recording, String> {
    let lower = text.to_ascii_lowercase();
    if lower.is_empty() || lower == "off" || lower == "none" {
        Ok(Recording::Off)
    } else if let Some(rest) = lower.strip_prefix("connect") {
        let addr = text[text.len() - rest.len()..].trim();
        Ok(Recording::Connect(if addr.is_empty() {
            Recording::DEFAULT_ADDR.into()
        } else {
            addr.into()
        }))
    } else if lower.starts_with("vtk ") {
        Ok(Recording::Vtk(PathBuf::from(text[4..].trim())))
    } else if lower.ends_with(".rrd") {
        let path = text.strip_prefix("save ").unwrap_or(text).trim();
        Ok(Recording::Save(PathBuf::from(path)))
    } else {
        Err(format!(
            "recording must be 'off', a path ending in .rrd, 'connect [ADDR]' or 'vtk DIR', got '{text}'"
        ))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn tiny() -> Preset {
        Preset::from_toml_str(
            "name = \"t\"\n[rod]\n[install]\n[hammer]\n[blow]\n",
            "t",
            &[],
        )
        .unwrap()
    }

    #[test]
    fn recording_text_forms() {
        assert_eq!(parse_recording("off").unwrap(), Recording::Off);
        assert_eq!(parse_recording("").unwrap(), Recording::Off);
        assert_eq!(
            parse_recording("out/a.rrd").unwrap(),
            Recording::Save("out/a.rrd".into())
        );
        assert_eq!(
            parse_recording("save b.rrd").unwrap(),
            Recording::Save("b.rrd".into())
        );
        assert_eq!(
            parse_recording("connect rerun+http://h:1/proxy").unwrap(),
            Recording::Connect("rerun+http://h:1/proxy".into())
        );
        assert_eq!(
            parse_recording("vtk out/pv").unwrap(),
            Recording::Vtk("out/pv".into())
        );
        assert!(parse_recording("video.mp4")
            .unwrap_err()
            .contains("'video.mp4'"));
    }

    #[test]
    fn integers_are_sent_as_integers_and_floats_as_floats() {
        let p = tiny();
        let (q, _) = apply_text(Param::Seed, "42", &p, &Recording::Off).unwrap();
        assert_eq!(q.seed, 42);
        let (q, _) = apply_text(Param::RodLength, "5", &p, &Recording::Off).unwrap();
        assert_eq!(q.rod.unwrap().length, 5.0);
        assert!(apply_text(Param::RodLength, "0", &p, &Recording::Off)
            .unwrap_err()
            .contains("rod.length must be positive, got 0"));
        assert!(apply_text(Param::BlowCount, "0", &p, &Recording::Off)
            .unwrap_err()
            .contains("blow.count must lie in [1, 1000], got 0"));
    }

    /// The driving model toggles with ←/→, takes its name typed, and refuses any other
    /// name through the preset's own validation.
    #[test]
    fn the_driving_model_toggles_and_refuses_other_names() {
        let p = tiny();
        let (q, _) = adjust(Param::Driving, 1, &p, &Recording::Off).unwrap();
        assert_eq!(q.driving.model, DrivingModel::Wave);
        let (q, _) = adjust(Param::Driving, 1, &q, &Recording::Off).unwrap();
        assert_eq!(q.driving.model, DrivingModel::Fairhurst);
        let (q, _) = apply_text(Param::Driving, "wave", &p, &Recording::Off).unwrap();
        assert_eq!(Param::Driving.value_text(&q, &Recording::Off), "wave");
        let err = apply_text(Param::Driving, "rigid", &p, &Recording::Off).unwrap_err();
        assert!(err.contains("driving.model"), "{err}");
    }

    #[test]
    fn stepping_rounds_to_the_step() {
        let p = tiny();
        let mut q = p.clone();
        for _ in 0..3 {
            q = adjust(Param::EtaD, -1, &q, &Recording::Off).unwrap().0;
        }
        assert_eq!(q.blow.unwrap().eta_d, 0.85);
        let (_, r) = adjust(Param::Recording, -1, &p, &Recording::Off).unwrap();
        assert!(matches!(r, Recording::Connect(_)));
    }
}
