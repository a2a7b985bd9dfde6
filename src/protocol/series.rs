//! The scalars of a blow's time series, each described once: its `blows.csv` column, its
//! legend, its recording path and how to read it from a [`BlowSample`]. The results writer,
//! the recorder and the TUI's charts iterate this table, so a new series is one row here.

use crate::protocol::events::BlowSample;

/// One scalar of a blow's series.
#[derive(Debug, Clone, Copy)]
pub struct SeriesQuantity {
    /// Column of `blows.csv` (name and SI unit).
    pub column: &'static str,
    /// Legend name with unit, for plots.
    pub label: &'static str,
    /// Entity path in a recording; `None` for a series that is only written to `blows.csv`.
    pub path: Option<&'static str>,
    /// Line colour in a recording (RGB).
    pub color: [u8; 3],
    /// The value in SI units (downwards positive for force, velocity and penetration).
    pub get: fn(&BlowSample) -> f64,
}

const fn q(
    column: &'static str,
    label: &'static str,
    path: Option<&'static str>,
    color: [u8; 3],
    get: fn(&BlowSample) -> f64,
) -> SeriesQuantity {
    SeriesQuantity {
        column,
        label,
        path,
        color,
        get,
    }
}

/// The force and velocity at the rod's top (F_drv and the rod's velocity for the rigid rod,
/// the bar's top under `wave`).
pub const PATH_TOP_FORCE: &str = "rod/top/force";
pub const PATH_TOP_VELOCITY: &str = "rod/top/velocity";

/// Every series in `blows.csv` order (after `blow` and `t_s`).
pub const BLOW_SERIES: [SeriesQuantity; 17] = [
    q(
        "f_drv_N",
        "F_drv (N)",
        Some("plots/force/F_drv"),
        [230, 85, 13],
        |s| s.f_drv,
    ),
    q(
        "f_soil_N",
        "F_soil (N)",
        Some("plots/force/F_soil"),
        [49, 130, 189],
        |s| s.f_soil,
    ),
    q(
        "velocity_m_s",
        "rod velocity (m/s)",
        Some("plots/rod/velocity"),
        [117, 107, 177],
        |s| s.velocity,
    ),
    q(
        "penetration_m",
        "penetration (m)",
        Some("plots/rod/penetration"),
        [49, 163, 84],
        |s| s.penetration,
    ),
    q(
        "w_h_J",
        "W_H (J)",
        Some("plots/energy/W_H"),
        [230, 85, 13],
        |s| s.w_h,
    ),
    q(
        "u_r_J",
        "U_R (J)",
        Some("plots/energy/U_R"),
        [49, 130, 189],
        |s| s.u_r,
    ),
    q(
        "e_blow_J",
        "E_blow (J)",
        Some("plots/energy/E_blow"),
        [255, 200, 0],
        |s| s.e_blow,
    ),
    q(
        "input_J",
        "input (J)",
        Some("plots/ledger/input"),
        [200, 200, 200],
        |s| s.ledger.input,
    ),
    q(
        "kinetic_J",
        "kinetic (J)",
        Some("plots/ledger/kinetic"),
        [230, 85, 13],
        |s| s.ledger.kinetic,
    ),
    q(
        "strain_J",
        "strain (J)",
        Some("plots/ledger/strain"),
        [49, 130, 189],
        |s| s.ledger.strain,
    ),
    q(
        "slip_J",
        "slip (J)",
        Some("plots/ledger/slip"),
        [49, 163, 84],
        |s| s.ledger.slip,
    ),
    q(
        "damping_J",
        "damping (J)",
        Some("plots/ledger/damping"),
        [117, 107, 177],
        |s| s.ledger.damping,
    ),
    q(
        "wall_work_J",
        "wall work (J)",
        Some("plots/ledger/wall_work"),
        [140, 86, 75],
        |s| s.ledger.wall_work,
    ),
    q(
        "residual_J",
        "residual (J)",
        Some("plots/ledger/residual"),
        [214, 39, 40],
        |s| s.ledger.residual,
    ),
    q(
        "unbalanced",
        "unbalanced force ratio",
        None,
        [0, 0, 0],
        |s| s.unbalanced,
    ),
    q(
        "f_top_N",
        "F_top (N)",
        Some(PATH_TOP_FORCE),
        [230, 85, 13],
        |s| s.f_top,
    ),
    q(
        "v_top_m_s",
        "v_top (m/s)",
        Some(PATH_TOP_VELOCITY),
        [117, 107, 177],
        |s| s.v_top,
    ),
];

/// The series of `column` (a name from [`BLOW_SERIES`]; panics on another, a programming
/// error caught by the tests of every caller).
pub fn series(column: &str) -> &'static SeriesQuantity {
    BLOW_SERIES
        .iter()
        .find(|q| q.column == column)
        .unwrap_or_else(|| panic!("no blow series named {column}"))
}

/// The header of `blows.csv`.
pub fn header() -> String {
    let mut h = String::from("blow,t_s");
    for q in &BLOW_SERIES {
        h.push(',');
        h.push_str(q.column);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_and_paths_are_unique_and_every_accessor_reads_its_own_field() {
        let mut cols: Vec<_> = BLOW_SERIES.iter().map(|q| q.column).collect();
        cols.sort_unstable();
        cols.dedup();
        assert_eq!(cols.len(), BLOW_SERIES.len());
        let mut paths: Vec<_> = BLOW_SERIES.iter().filter_map(|q| q.path).collect();
        let n = paths.len();
        paths.sort_unstable();
        paths.dedup();
        assert_eq!(paths.len(), n);
        // A sample whose every series holds a distinct value: each accessor must find its
        // own, so two rows reading the same field would show up as a repeated value.
        let mut s = BlowSample::default();
        let fields: [&mut f64; 17] = [
            &mut s.f_drv,
            &mut s.f_soil,
            &mut s.velocity,
            &mut s.penetration,
            &mut s.w_h,
            &mut s.u_r,
            &mut s.e_blow,
            &mut s.ledger.input,
            &mut s.ledger.kinetic,
            &mut s.ledger.strain,
            &mut s.ledger.slip,
            &mut s.ledger.damping,
            &mut s.ledger.wall_work,
            &mut s.ledger.residual,
            &mut s.unbalanced,
            &mut s.f_top,
            &mut s.v_top,
        ];
        for (k, f) in fields.into_iter().enumerate() {
            *f = k as f64 + 1.0;
        }
        let got: Vec<f64> = BLOW_SERIES.iter().map(|q| (q.get)(&s)).collect();
        let want: Vec<f64> = (1..=17).map(f64::from).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn the_header_keeps_the_column_order_of_existing_blows_csv_files() {
        assert_eq!(
            header(),
            "blow,t_s,f_drv_N,f_soil_N,velocity_m_s,penetration_m,w_h_J,u_r_J,e_blow_J,input_J,\
             kinetic_J,strain_J,slip_J,damping_J,wall_work_J,residual_J,unbalanced,f_top_N,\
             v_top_m_s"
        );
    }
}
