//! Tracker extrinsics: the rigid transform camera → cell fitted from measured point pairs.
//!
//! Input → output: pairs (a point in the tracker's camera frame, the same point in the cell
//! frame, metres) → the 4×4 transform `T` with `p_cell = R · p_cam + t`, the residual
//! `|T · p_cam − p_cell|` of every pair and their RMS ([`fit_rigid`]). `forewarn calibrate`
//! reads the pairs from a CSV file ([`parse_points_csv`], layout in `docs/calibration.md`),
//! prints the residuals and writes the transform as a `[tracker] extrinsics` TOML snippet
//! ([`config_snippet`]).
//!
//! The solution is Kabsch's / Umeyama's without scale: centre both point sets, take the SVD
//! `H = U Σ Vᵀ` of the cross-covariance `H = Σ (a_i − ā)(b_i − b̄)ᵀ`, and
//! `R = V · diag(1, 1, d) · Uᵀ` with `d = sign(det(V Uᵀ))`, so that a configuration that a
//! mirror image would fit better (coplanar points, or noise on nearly coplanar ones) still
//! gives a proper rotation (`det R = +1`); `t = b̄ − R ā`. It minimises the sum of squared
//! residuals over all rotations and translations. A scale is not fitted: both frames are in
//! metres, and a fitted scale would hide a unit or measuring error instead of showing it as
//! residual.
//!
//! Degenerate input is an error ([`CalibrationError`]), never a panic: fewer than
//! [`MIN_PAIRS`] pairs, a non-finite coordinate, or points that do not fix a rotation. The
//! last is checked on both sides with one stated tolerance, [`MIN_SPREAD_M`]: the RMS spread
//! of the points along their second principal axis (the square root of the second eigenvalue
//! of the centred scatter matrix `Σ (p_i − p̄)(p_i − p̄)ᵀ / n`) must reach it. Points that all
//! lie within about that distance of one line (collinear), or of one point (coincident),
//! leave the rotation about that line undetermined. The cross-covariance must then have a
//! second singular value `σ₂(H) / n ≥ (MIN_SPREAD_M / 2)²`, which pairs of two well-spread
//! sets that do not correspond (e.g. shuffled rows) can miss.
//!
//! Not yet wired into the sidecar: the configuration parser (`crates/sidecar/src/config.rs`) is to read the
//! `[tracker] extrinsics` key this module writes (16 numbers, row-major camera → cell) and to
//! transform the tracker's points with it, and the fit's RMS residual is to enter the SSM's
//! `Z_d` (the person's position uncertainty, [`crate::ssm`]) with the rule *the residual can
//! only raise `Z_d`, never lower it*: the configured `Z_d` stays the floor. Until then the
//! written file is for the operator to merge and the RMS is in its comment.
//!
//! Not on the per-frame path: an offline set-up step.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Matrix3, SVD, Vector3};

use crate::geom::Vec3;

/// The fewest pairs a fit accepts (three non-collinear points fix a rigid transform; with
/// exactly three the residuals show nothing, so `docs/calibration.md` asks for four or more).
pub const MIN_PAIRS: usize = 3;

/// The degeneracy tolerance, m: the RMS spread of each side's points along their second
/// principal axis must reach it (module doc). 1 cm: with the tracker's ~1 mm noise, points
/// spread less than that about a line leave the rotation about it uncertain by several
/// degrees.
pub const MIN_SPREAD_M: f64 = 0.01;

/// The default refusal threshold of `forewarn calibrate --max-rms-m`, m.
pub const DEFAULT_MAX_RMS_M: f64 = 0.01;

/// The CSV header `forewarn calibrate` expects.
pub const CSV_HEADER: [&str; 6] = ["cam_x", "cam_y", "cam_z", "cell_x", "cell_y", "cell_z"];

/// One measured point: where the tracker's camera saw it and where it is in the cell, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointPair {
    /// The point in the camera frame.
    pub cam: Vec3,
    /// The same point in the cell frame.
    pub cell: Vec3,
}

/// Which frame's points a degeneracy error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The camera-frame points.
    Camera,
    /// The cell-frame points.
    Cell,
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Side::Camera => "camera",
            Side::Cell => "cell",
        })
    }
}

/// Why a fit was refused. Pair numbers count from 1 in the order given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Fewer than [`MIN_PAIRS`] pairs.
    #[error(
        "{n} point pair(s): a rigid transform needs at least {MIN_PAIRS} non-collinear pairs (4 or more well spread to check the fit)"
    )]
    TooFewPairs {
        /// How many were given.
        n: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("pair {pair}: the {side} point {value:?} is not finite")]
    NonFinite {
        /// The pair, from 1.
        pair: usize,
        /// Which of its points.
        side: Side,
        /// The point.
        value: Vec3,
    },
    /// All points of one side within [`MIN_SPREAD_M`] of one point.
    #[error(
        "the {side} points are coincident (RMS spread {spread_m:.4} m < {tol_m} m): they do not fix a rotation; \
         measure at least 4 points spread over the cell"
    )]
    Coincident {
        /// Which side.
        side: Side,
        /// The points' RMS distance from their centroid, m.
        spread_m: f64,
        /// The tolerance, [`MIN_SPREAD_M`].
        tol_m: f64,
    },
    /// All points of one side near one line.
    #[error(
        "the {side} points are collinear (RMS spread off their line {spread_m:.4} m < {tol_m} m): the rotation \
         about that line is not determined; add points away from the line"
    )]
    Collinear {
        /// Which side.
        side: Side,
        /// The RMS spread along the second principal axis, m.
        spread_m: f64,
        /// The tolerance, [`MIN_SPREAD_M`].
        tol_m: f64,
    },
    /// Both sides are well spread but the cross-covariance is (near) rank one: the pairs do
    /// not correspond to one rigid motion.
    #[error(
        "the pairs do not determine a rotation (second singular value of the cross-covariance {sigma2:.3e} m² < {tol:.3e} m²): \
         are the rows paired correctly?"
    )]
    Undetermined {
        /// σ₂(H) / n, m².
        sigma2: f64,
        /// The tolerance, (MIN_SPREAD_M / 2)².
        tol: f64,
    },
    /// The SVD did not converge or gave non-finite numbers (coordinates too large).
    #[error("the fit's numbers are not finite or the SVD did not converge (coordinates of {max_abs_m:e} m?)")]
    Numerical {
        /// The largest absolute coordinate given, m.
        max_abs_m: f64,
    },
    /// The RMS residual exceeds the threshold.
    #[error(
        "RMS residual {rms_m:.4} m exceeds the limit {max_rms_m} m (largest: pair {worst_pair}, {worst_m:.4} m): \
         the pairs are not consistent with one rigid transform; check or re-measure that pair"
    )]
    RmsTooLarge {
        /// The fit's RMS residual, m.
        rms_m: f64,
        /// The limit, m.
        max_rms_m: f64,
        /// The pair with the largest residual, from 1.
        worst_pair: usize,
        /// Its residual, m.
        worst_m: f64,
    },
}

/// A fitted camera → cell transform.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The rotation `R` (proper: `det R = +1`).
    pub rotation: Matrix3<f64>,
    /// The translation `t`, m.
    pub translation: Vector3<f64>,
    /// `|R · cam_i + t − cell_i|` per pair, in the order given, m.
    pub residuals_m: Vec<f64>,
    /// The RMS of the residuals, m.
    pub rms_m: f64,
}

impl Calibration {
    /// The homogeneous 4×4 transform camera → cell, `[row][column]`.
    pub fn transform(&self) -> [[f64; 4]; 4] {
        let (r, t) = (&self.rotation, &self.translation);
        [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)], t[0]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)], t[1]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// The 4×4 transform as 16 numbers, row-major (the JSON and the TOML key).
    pub fn transform_row_major(&self) -> [f64; 16] {
        let m = self.transform();
        std::array::from_fn(|k| m[k / 4][k % 4])
    }

    /// A camera-frame point in the cell frame.
    pub fn apply(&self, cam: Vec3) -> Vec3 {
        let p = self.rotation * Vector3::from(cam) + self.translation;
        [p[0], p[1], p[2]]
    }

    /// The largest residual: its pair number (from 1) and value, m.
    pub fn worst(&self) -> (usize, f64) {
        let mut best = (1, 0.0);
        for (i, &r) in self.residuals_m.iter().enumerate() {
            if r > best.1 {
                best = (i + 1, r);
            }
        }
        best
    }

    /// `Ok` when the RMS residual is at most `max_rms_m`; else [`CalibrationError::RmsTooLarge`]
    /// (also for a NaN RMS or limit: the unsafe side).
    pub fn check_rms(&self, max_rms_m: f64) -> Result<(), CalibrationError> {
        if self.rms_m <= max_rms_m {
            return Ok(());
        }
        let (worst_pair, worst_m) = self.worst();
        Err(CalibrationError::RmsTooLarge { rms_m: self.rms_m, max_rms_m, worst_pair, worst_m })
    }

    /// The JSON of `forewarn calibrate --json`, keys in this order:
    /// `{"transform": [16 numbers, row-major], "residuals_m": [...], "rms_m": x}`.
    pub fn to_json(&self) -> String {
        #[derive(serde::Serialize)]
        struct Out<'a> {
            transform: [f64; 16],
            residuals_m: &'a [f64],
            rms_m: f64,
        }
        let out = Out { transform: self.transform_row_major(), residuals_m: &self.residuals_m, rms_m: self.rms_m };
        // plain numbers and arrays of finite floats: serialising cannot fail
        serde_json::to_string(&out).unwrap_or_default()
    }
}

/// Fits the rigid transform camera → cell to `pairs` (module doc). Does not look at the RMS:
/// see [`Calibration::check_rms`].
pub fn fit_rigid(pairs: &[PointPair]) -> Result<Calibration, CalibrationError> {
    if pairs.len() < MIN_PAIRS {
        return Err(CalibrationError::TooFewPairs { n: pairs.len() });
    }
    for (i, p) in pairs.iter().enumerate() {
        for (side, v) in [(Side::Camera, p.cam), (Side::Cell, p.cell)] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(CalibrationError::NonFinite { pair: i + 1, side, value: v });
            }
        }
    }
    let max_abs_m = pairs.iter().flat_map(|p| p.cam.iter().chain(p.cell.iter())).fold(0.0f64, |m, x| m.max(x.abs()));
    let numerical = CalibrationError::Numerical { max_abs_m };
    let n = pairs.len() as f64;
    let cam: Vec<Vector3<f64>> = pairs.iter().map(|p| Vector3::from(p.cam)).collect();
    let cell: Vec<Vector3<f64>> = pairs.iter().map(|p| Vector3::from(p.cell)).collect();
    let ca = cam.iter().sum::<Vector3<f64>>() / n;
    let cb = cell.iter().sum::<Vector3<f64>>() / n;
    check_spread(Side::Camera, &cam, &ca, n)?;
    check_spread(Side::Cell, &cell, &cb, n)?;

    let mut h = Matrix3::zeros();
    for (a, b) in cam.iter().zip(&cell) {
        h += (a - ca) * (b - cb).transpose();
    }
    if !h.iter().all(|x| x.is_finite()) {
        return Err(numerical);
    }
    let svd = SVD::try_new(h, true, true, f64::EPSILON, 10_000).ok_or(numerical.clone())?;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else { return Err(numerical) };
    let tol = (MIN_SPREAD_M / 2.0).powi(2);
    // sorted descending by `SVD::try_new`
    let sigma2 = svd.singular_values[1] / n;
    if !(sigma2 >= tol) {
        return Err(CalibrationError::Undetermined { sigma2, tol });
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    // the sign flip goes on the smallest singular value's direction (the last column)
    let rotation = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let translation = cb - rotation * ca;
    let residuals_m: Vec<f64> = cam.iter().zip(&cell).map(|(a, b)| (rotation * a + translation - b).norm()).collect();
    let rms_m = (residuals_m.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    if !(rotation.iter().chain(translation.iter()).all(|x| x.is_finite()) && rms_m.is_finite()) {
        return Err(numerical);
    }
    Ok(Calibration { rotation, translation, residuals_m, rms_m })
}

/// The degeneracy check of one side (module doc).
fn check_spread(side: Side, pts: &[Vector3<f64>], centre: &Vector3<f64>, n: f64) -> Result<(), CalibrationError> {
    let mut s = Matrix3::zeros();
    for p in pts {
        let d = p - centre;
        s += d * d.transpose();
    }
    s /= n;
    let max_abs_m = pts.iter().flat_map(|p| p.iter()).fold(0.0f64, |m, x| m.max(x.abs()));
    if !s.iter().all(|x| x.is_finite()) {
        return Err(CalibrationError::Numerical { max_abs_m });
    }
    let mut ev: Vec<f64> = s.symmetric_eigenvalues().iter().map(|e| e.max(0.0)).collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    let total_m = ev.iter().sum::<f64>().sqrt();
    if !(total_m >= MIN_SPREAD_M) {
        return Err(CalibrationError::Coincident { side, spread_m: total_m, tol_m: MIN_SPREAD_M });
    }
    let second_m = ev[1].sqrt();
    if !(second_m >= MIN_SPREAD_M) {
        return Err(CalibrationError::Collinear { side, spread_m: second_m, tol_m: MIN_SPREAD_M });
    }
    Ok(())
}

/// The pairs of a calibration CSV and the line (from 1) each came from.
#[derive(Debug, Clone, PartialEq)]
pub struct PointsFile {
    /// The pairs, in file order.
    pub pairs: Vec<PointPair>,
    /// `lines[i]`: the file line of `pairs[i]`.
    pub lines: Vec<usize>,
}

/// Parses a calibration CSV: the header [`CSV_HEADER`] (exactly those six columns, in that
/// order), then one pair per row, metres. Blank lines and lines starting with `#` are skipped.
/// Errors read `FILE:LINE: column K (NAME): ...`. Does not check the count or the geometry:
/// that is [`fit_rigid`]'s.
pub fn parse_points_csv(text: &str, file: &Path) -> anyhow::Result<PointsFile> {
    let f = file.display();
    let mut rows = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((hl, header)) = rows.next() else {
        anyhow::bail!("{f}: empty: expected the header `{}` and one point pair per row", CSV_HEADER.join(","));
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    if names != CSV_HEADER {
        anyhow::bail!("{f}:{hl}: expected the header `{}`, found `{header}`", CSV_HEADER.join(","));
    }
    let mut out = PointsFile { pairs: Vec::new(), lines: Vec::new() };
    for (ln, row) in rows {
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != CSV_HEADER.len() {
            anyhow::bail!(
                "{f}:{ln}: expected {} comma-separated numbers ({}), found {}",
                CSV_HEADER.len(),
                CSV_HEADER.join(","),
                fields.len()
            );
        }
        let mut x = [0.0; 6];
        for (k, field) in fields.iter().enumerate() {
            x[k] = match field.parse::<f64>() {
                Ok(v) if v.is_finite() => v,
                _ => {
                    anyhow::bail!("{f}:{ln}: column {} ({}): expected a finite number (m), found `{field}`", k + 1, CSV_HEADER[k])
                }
            };
        }
        out.pairs.push(PointPair { cam: [x[0], x[1], x[2]], cell: [x[3], x[4], x[5]] });
        out.lines.push(ln);
    }
    Ok(out)
}

/// The TOML file of `forewarn calibrate --write-config`: a comment with the source, the RMS
/// and the date, and a `[tracker]` section with `extrinsics` (16 numbers, row-major camera →
/// cell). `date` is written as given (e.g. `2026-12-24 12:00 UTC`).
pub fn config_snippet(cal: &Calibration, source: &Path, date: &str) -> String {
    let (worst_pair, worst_m) = cal.worst();
    let mut s = String::new();
    let _ = writeln!(s, "# Tracker extrinsics written by `forewarn calibrate` from {}, {date}", source.display());
    let _ = writeln!(
        s,
        "# {} point pairs, RMS residual {:.4} m (largest: pair {worst_pair}, {worst_m:.4} m).",
        cal.residuals_m.len(),
        cal.rms_m
    );
    let _ = writeln!(s, "# The RMS residual can only raise the SSM's Z_d (human position uncertainty), never lower it.");
    let _ = writeln!(s, "[tracker]");
    let _ = writeln!(s, "# camera -> cell, 4x4 row-major: p_cell = T * p_cam (metres)");
    let _ = writeln!(s, "extrinsics = [");
    for row in cal.transform() {
        let cells: Vec<String> = row.iter().map(|x| format!("{x:?}")).collect();
        let _ = writeln!(s, "    {},", cells.join(", "));
    }
    let _ = writeln!(s, "]");
    let _ = writeln!(s, "# the sidecar raises hazard.ssm.human_uncertainty_m (Z_d) to at least this");
    let _ = writeln!(s, "residual_rms_m = {:?}", cal.rms_m);
    s
}

/// A wall-clock time as `YYYY-MM-DD HH:MM UTC` (the date of the written file; no time-zone
/// database needed).
pub fn utc_stamp(t: std::time::SystemTime) -> String {
    let secs = t.duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // days since 1970-01-01 → civil date (H. Hinnant's algorithm)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02} {:02}:{:02} UTC", rem / 3_600, rem % 3_600 / 60)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use nalgebra::{Rotation3, Unit};

    /// A rotation of `deg` degrees about a tilted axis and a ~1 m translation.
    fn known(deg: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let axis = Unit::new_normalize(Vector3::new(0.3, -0.5, 0.81));
        (Rotation3::from_axis_angle(&axis, deg.to_radians()).into_inner(), Vector3::new(0.62, -0.45, 0.71))
    }

    /// `n` cell points uniform in a box of `size` m (centred in x and y, from the floor up),
    /// their camera points by the inverse of (r, t), and `noise_m` Gaussian noise on the
    /// camera side.
    fn pairs_in(n: usize, size: Vec3, r: &Matrix3<f64>, t: &Vector3<f64>, noise_m: f64, seed: u64) -> Vec<PointPair> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| {
                let [sx, sy, sz] = size;
                let cell = Vector3::new(rng.uniform(-sx / 2.0, sx / 2.0), rng.uniform(-sy / 2.0, sy / 2.0), rng.uniform(0.0, sz));
                let cam = r.transpose() * (cell - t) + Vector3::from(rng.jitter(noise_m));
                PointPair { cam: cam.into(), cell: cell.into() }
            })
            .collect()
    }

    /// [`pairs_in`] a 1.2 × 1.0 × 0.8 m box (a bench-sized spread).
    fn pairs(n: usize, r: &Matrix3<f64>, t: &Vector3<f64>, noise_m: f64, seed: u64) -> Vec<PointPair> {
        pairs_in(n, [1.2, 1.0, 0.8], r, t, noise_m, seed)
    }

    fn rotation_error_deg(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        Rotation3::from_matrix_unchecked(a.transpose() * b).angle().to_degrees()
    }

    #[test]
    fn calib_recovers_a_known_transform_from_noisy_points() {
        // 20 pairs spread over a cell-sized 2.0 × 1.5 × 1.0 m volume, 1 mm noise: every seed
        // within 2 mm and 0.1° (over 500 seeds, `calib_recovery_statistics`: max 1.5 mm, 0.100°)
        for (deg, seed) in [(7.0, 1), (12.0, 2), (35.0, 3), (170.0, 4), (3.0, 5), (60.0, 6)] {
            let (r, t) = known(deg);
            let p = pairs_in(20, [2.0, 1.5, 1.0], &r, &t, 0.001, seed);
            let cal = fit_rigid(&p).unwrap();
            let dt = (cal.translation - t).norm();
            let dr = rotation_error_deg(&r, &cal.rotation);
            eprintln!(
                "{deg}°, 20 pairs: translation error {:.3} mm, rotation error {dr:.4}°, RMS {:.3} mm",
                dt * 1e3,
                cal.rms_m * 1e3
            );
            assert!(dt < 0.002, "translation error {dt} m");
            assert!(dr < 0.1, "rotation error {dr}°");
            assert!((cal.rotation.determinant() - 1.0).abs() < 1e-9);
            assert!(cal.rms_m < 0.003 && cal.check_rms(DEFAULT_MAX_RMS_M).is_ok());
            assert_eq!(cal.residuals_m.len(), 20);
            // the 4×4 form agrees with R, t
            let m = cal.transform_row_major();
            assert_eq!(&m[12..], &[0.0, 0.0, 0.0, 1.0]);
            assert_eq!([m[3], m[7], m[11]], [cal.translation[0], cal.translation[1], cal.translation[2]]);
            assert_eq!(m[1], cal.rotation[(0, 1)]);
            let q = cal.apply(p[0].cam);
            assert!((Vector3::from(q) - Vector3::from(p[0].cell)).norm() < 0.005);
        }
        // 8 pairs on a bench-sized 1.2 × 1.0 × 0.8 m spread: within the targets on average
        // over 50 seeds (a single draw can miss them: the max over 500 is 4.1 mm, 0.28°)
        let (mut mt, mut mr) = (0.0, 0.0);
        for seed in 0..50 {
            let (r, t) = known(5.0 + seed as f64);
            let cal = fit_rigid(&pairs(8, &r, &t, 0.001, 100 + seed)).unwrap();
            mt += (cal.translation - t).norm() / 50.0;
            mr += rotation_error_deg(&r, &cal.rotation) / 50.0;
        }
        eprintln!("8 pairs, 50 seeds: mean translation error {:.3} mm, mean rotation error {mr:.4}°", mt * 1e3);
        assert!(mt < 0.002 && mr < 0.1, "{mt} m, {mr}°");
    }

    #[test]
    fn calib_exact_points_give_zero_residuals() {
        let (r, t) = known(20.0);
        let cal = fit_rigid(&pairs(5, &r, &t, 0.0, 9)).unwrap();
        assert!(cal.rms_m < 1e-12, "{}", cal.rms_m);
        assert!((cal.rotation - r).norm() < 1e-12 && (cal.translation - t).norm() < 1e-12);
    }

    /// The determinant of the orthogonal fit without the sign correction (`V Uᵀ`): −1 when
    /// a mirror image fits the pairs better than any rotation.
    fn unconstrained_det(p: &[PointPair]) -> f64 {
        let n = p.len() as f64;
        let ca = p.iter().map(|q| Vector3::from(q.cam)).sum::<Vector3<f64>>() / n;
        let cb = p.iter().map(|q| Vector3::from(q.cell)).sum::<Vector3<f64>>() / n;
        let h: Matrix3<f64> = p.iter().map(|q| (Vector3::from(q.cam) - ca) * (Vector3::from(q.cell) - cb).transpose()).sum();
        let svd = h.svd(true, true);
        (svd.v_t.unwrap().transpose() * svd.u.unwrap().transpose()).determinant()
    }

    #[test]
    fn calib_reflection_prone_configuration_gives_a_proper_rotation() {
        // nearly coplanar points (a grid on the bench) with noise on both sides: the
        // cross-covariance's third singular value is noise, and in many trials a mirror
        // image fits better than any rotation
        let (r, t) = known(25.0);
        let mut rng = Rng::new(5);
        let mut flips = 0;
        for trial in 0..40 {
            let p: Vec<PointPair> = (0..6)
                .map(|k| {
                    let cell = Vector3::new(0.3 * (k % 3) as f64, 0.4 * (k / 3) as f64, 0.0);
                    let cam = r.transpose() * (cell - t) + Vector3::from(rng.jitter(0.001));
                    let cell = cell + Vector3::from(rng.jitter(0.001));
                    PointPair { cam: cam.into(), cell: cell.into() }
                })
                .collect();
            flips += usize::from(unconstrained_det(&p) < 0.0);
            let cal = fit_rigid(&p).unwrap();
            assert!((cal.rotation.determinant() - 1.0).abs() < 1e-9, "trial {trial}");
            let dr = rotation_error_deg(&r, &cal.rotation);
            assert!(dr < 0.5, "trial {trial}: {dr}°");
        }
        eprintln!("coplanar grid: {flips} of 40 trials a mirror fits better");
        assert!(flips > 0, "the configuration exercised the reflection case");
        // a mirrored point set (the cell side reflected in z = 0): the unconstrained fit is a
        // reflection; the fit stays a rotation and shows the mismatch as residual
        let mut p = pairs(8, &r, &t, 0.0, 6);
        for q in &mut p {
            q.cell[2] = -q.cell[2];
        }
        assert!(unconstrained_det(&p) < 0.0);
        let cal = fit_rigid(&p).unwrap();
        assert!((cal.rotation.determinant() - 1.0).abs() < 1e-9);
        assert!(cal.rms_m > 0.05, "a mirror image is not a rigid motion: {}", cal.rms_m);
        assert!(cal.check_rms(DEFAULT_MAX_RMS_M).is_err());
    }

    #[test]
    #[ignore = "statistics of the recovery errors over seeds, printed"]
    fn calib_recovery_statistics() {
        for (n, size) in [
            (8, [1.2, 1.0, 0.8]),
            (12, [1.2, 1.0, 0.8]),
            (20, [1.2, 1.0, 0.8]),
            (8, [2.0, 1.5, 1.0]),
            (12, [2.0, 1.5, 1.0]),
            (20, [2.0, 1.5, 1.0]),
        ] {
            let (mut wt, mut wr, mut st, mut sr) = (0.0f64, 0.0f64, 0.0, 0.0);
            for seed in 0..500 {
                let (r, t) = known(5.0 + (seed % 40) as f64);
                let cal = fit_rigid(&pairs_in(n, size, &r, &t, 0.001, 1000 + seed)).unwrap();
                let dt = (cal.translation - t).norm() * 1e3;
                let dr = rotation_error_deg(&r, &cal.rotation);
                wt = wt.max(dt);
                wr = wr.max(dr);
                st += dt / 500.0;
                sr += dr / 500.0;
            }
            eprintln!("{n} pairs in {size:?} m: translation mean {st:.3} max {wt:.3} mm, rotation mean {sr:.4} max {wr:.4}°");
        }
    }

    #[test]
    fn calib_refuses_too_few_non_finite_collinear_and_coincident_points() {
        let (r, t) = known(10.0);
        let p = pairs(8, &r, &t, 0.001, 7);
        assert_eq!(fit_rigid(&p[..2]), Err(CalibrationError::TooFewPairs { n: 2 }));
        assert_eq!(fit_rigid(&[]), Err(CalibrationError::TooFewPairs { n: 0 }));
        let mut bad = p.clone();
        bad[3].cell[1] = f64::NAN;
        assert!(matches!(fit_rigid(&bad), Err(CalibrationError::NonFinite { pair: 4, side: Side::Cell, .. })));
        bad[3].cell[1] = 0.0;
        bad[2].cam[0] = f64::INFINITY;
        assert!(matches!(fit_rigid(&bad), Err(CalibrationError::NonFinite { pair: 3, side: Side::Camera, .. })));
        // collinear, with noise below the tolerance
        let mut rng = Rng::new(8);
        let line: Vec<PointPair> = (0..10)
            .map(|k| {
                let cell = Vector3::new(0.1 * k as f64, 0.05 * k as f64, 0.5) + Vector3::from(rng.jitter(0.001));
                PointPair { cam: (r.transpose() * (cell - t)).into(), cell: cell.into() }
            })
            .collect();
        let e = fit_rigid(&line).unwrap_err();
        assert!(matches!(e, CalibrationError::Collinear { side: Side::Camera, .. }), "{e}");
        assert!(e.to_string().contains("collinear"), "{e}");
        // coincident: every point the same (within noise)
        let same: Vec<PointPair> =
            (0..5).map(|k| PointPair { cam: [0.1, 0.2, 0.3 + 1e-4 * k as f64], cell: [1.0, 1.0, 1.0] }).collect();
        assert!(matches!(fit_rigid(&same), Err(CalibrationError::Coincident { side: Side::Camera, .. })));
        // three points, two of them the same: collinear
        let mut three = p[..3].to_vec();
        three[2] = three[1];
        assert!(matches!(fit_rigid(&three), Err(CalibrationError::Collinear { .. })));
        // both sides spread, the cell side collinear only
        let mut flat = p.clone();
        for (k, q) in flat.iter_mut().enumerate() {
            q.cell = [0.1 * k as f64, 0.0, 0.0];
        }
        assert!(matches!(fit_rigid(&flat), Err(CalibrationError::Collinear { side: Side::Cell, .. })));
        // both sides well spread, but paired so that the cross-covariance has rank one
        let pp = |cam: Vec3, cell: Vec3| PointPair { cam, cell };
        let skew = [
            pp([0.5, 0.0, 1.0], [0.5, 0.0, 0.0]),
            pp([-0.5, 0.0, 1.0], [-0.5, 0.0, 0.0]),
            pp([0.0, 0.5, 1.0], [0.0, 0.5, 0.0]),
            pp([0.0, -0.5, 1.0], [0.0, 0.5, 0.0]),
        ];
        let e = fit_rigid(&skew).unwrap_err();
        assert!(matches!(e, CalibrationError::Undetermined { .. }), "{e}");
        // huge coordinates: an error, not a panic
        let mut huge = p.clone();
        huge[0].cam = [1e300, -1e300, 1e300];
        assert!(fit_rigid(&huge).is_err());
    }

    #[test]
    fn calib_one_pair_moved_5_cm_is_refused_by_the_rms() {
        let (r, t) = known(15.0);
        let mut p = pairs(10, &r, &t, 0.001, 11);
        p[4].cell[0] += 0.05;
        let cal = fit_rigid(&p).unwrap();
        assert!(cal.rms_m > 0.01, "RMS {}", cal.rms_m);
        let e = cal.check_rms(DEFAULT_MAX_RMS_M).unwrap_err();
        assert!(matches!(e, CalibrationError::RmsTooLarge { worst_pair: 5, .. }), "{e}");
        eprintln!("one pair moved 5 cm: RMS {:.4} m, {e}", cal.rms_m);
        assert!(cal.check_rms(f64::NAN).is_err());
    }

    #[test]
    fn calib_csv_parse_and_errors_name_file_line_and_column() {
        let f = Path::new("pts.csv");
        let ok = parse_points_csv(
            "# measured 2026-12-24\ncam_x,cam_y,cam_z,cell_x,cell_y,cell_z\n1,2,3,4,5,6\n\n 0.5, 0, 0 ,1,1,1\r\n",
            f,
        )
        .unwrap();
        assert_eq!(ok.pairs.len(), 2);
        assert_eq!(ok.lines, vec![3, 5]);
        assert_eq!(ok.pairs[1], PointPair { cam: [0.5, 0.0, 0.0], cell: [1.0, 1.0, 1.0] });
        let e = parse_points_csv("cam_x,cam_y,cam_z,cell_x,cell_y,cell_z\n1,2,3,4,5,6\n1,2,x,4,5,6\n", f).unwrap_err();
        assert_eq!(e.to_string(), "pts.csv:3: column 3 (cam_z): expected a finite number (m), found `x`");
        let e = parse_points_csv("cam_x,cam_y,cam_z,cell_x,cell_y,cell_z\n1,2,3,4,5,nan\n", f).unwrap_err();
        assert!(e.to_string().starts_with("pts.csv:2: column 6 (cell_z)"), "{e}");
        let e = parse_points_csv("cam_x,cam_y,cam_z,cell_x,cell_y,cell_z\n1,2,3,4,5\n", f).unwrap_err();
        assert!(e.to_string().starts_with("pts.csv:2: expected 6"), "{e}");
        let e = parse_points_csv("x,y,z,X,Y,Z\n", f).unwrap_err();
        assert!(e.to_string().starts_with("pts.csv:1: expected the header"), "{e}");
        assert!(parse_points_csv("", f).unwrap_err().to_string().starts_with("pts.csv: empty"));
    }

    #[test]
    fn calib_config_snippet_is_toml_with_the_transform_row_major() {
        let (r, t) = known(30.0);
        let cal = fit_rigid(&pairs(8, &r, &t, 0.001, 12)).unwrap();
        let s = config_snippet(&cal, Path::new("pts.csv"), "2026-12-24 12:00 UTC");
        let v: toml::Table = toml::from_str(&s).unwrap();
        let x: Vec<f64> = v["tracker"]["extrinsics"].as_array().unwrap().iter().map(|x| x.as_float().unwrap()).collect();
        assert_eq!(x, cal.transform_row_major().to_vec());
        assert!(s.contains("RMS residual") && s.contains("2026-12-24"), "{s}");
        // what it writes is what the sidecar reads: the transform checked, Z_d at least the RMS
        let settings = crate::config::RawConfig::from_toml_str(&s, "snippet").unwrap().validate().expect("the sidecar takes it");
        let e = settings.extrinsics.expect("extrinsics");
        assert_eq!((e.t, e.r[0]), ([x[3], x[7], x[11]], [x[0], x[1], x[2]]));
        assert!(settings.hazard.ssm.human_uncertainty_m >= cal.rms_m);
        let text = cal.to_json();
        assert!(
            text.starts_with("{\"transform\":[") && text.contains("],\"residuals_m\":[") && text.contains("],\"rms_m\":"),
            "{text}"
        );
        let j: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(j["transform"].as_array().unwrap().len(), 16);
        assert_eq!(j["rms_m"].as_f64().unwrap(), cal.rms_m);
    }

    #[test]
    fn calib_utc_stamp() {
        let at = |s: u64| utc_stamp(std::time::UNIX_EPOCH + std::time::Duration::from_secs(s));
        assert_eq!(at(0), "1970-01-01 00:00 UTC");
        assert_eq!(at(951_782_400 + 3_600 * 13 + 60 * 5), "2000-02-29 13:05 UTC");
        assert_eq!(at(1_798_070_400), "2026-12-24 00:00 UTC");
    }
}
