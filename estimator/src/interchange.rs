//! The interchange CSV: one row per sample, SI units, the project's frames.
//!
//! Columns (header required, any order, extra columns ignored):
//! `t, tau2, q2_opt, q1_hall, q2_hall, ax, ay, az, gx, gy, gz`. Row k is sampled at t_k; `tau2` acts from
//! t_k to t_{k+1} (zero-order hold). Values are written in Rust's shortest round-trip form, so a
//! read–write cycle is lossless.

use std::io::{BufRead, Write};
use std::path::Path;

/// The required columns, in the order they are written.
pub const COLUMNS: [&str; 11] = [
    "t", "tau2", "q2_opt", "q1_hall", "q2_hall", "ax", "ay", "az", "gx", "gy", "gz",
];

/// One sample of the interchange format.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InterchangeRow {
    /// Time [s].
    pub t: f64,
    /// Knee torque from t to the next row [N·m].
    pub tau2: f64,
    /// Knee angle, optical encoder [rad].
    pub q2_opt: f64,
    /// Pivot angle, Hall encoder [rad].
    pub q1_hall: f64,
    /// Knee angle, Hall encoder [rad].
    pub q2_hall: f64,
    /// Accelerometer x_s [m/s²].
    pub ax: f64,
    /// Accelerometer y_s [m/s²].
    pub ay: f64,
    /// Accelerometer z_s [m/s²].
    pub az: f64,
    /// Gyroscope x_s [rad/s].
    pub gx: f64,
    /// Gyroscope y_s [rad/s].
    pub gy: f64,
    /// Gyroscope z_s [rad/s].
    pub gz: f64,
}

impl InterchangeRow {
    /// Values in [`COLUMNS`] order.
    pub fn values(&self) -> [f64; 11] {
        [
            self.t,
            self.tau2,
            self.q2_opt,
            self.q1_hall,
            self.q2_hall,
            self.ax,
            self.ay,
            self.az,
            self.gx,
            self.gy,
            self.gz,
        ]
    }

    /// From values in [`COLUMNS`] order.
    pub fn from_values(v: [f64; 11]) -> Self {
        Self {
            t: v[0],
            tau2: v[1],
            q2_opt: v[2],
            q1_hall: v[3],
            q2_hall: v[4],
            ax: v[5],
            ay: v[6],
            az: v[7],
            gx: v[8],
            gy: v[9],
            gz: v[10],
        }
    }
}

/// Errors reading an interchange CSV. Lines and columns are 1-based.
#[derive(Debug, thiserror::Error)]
pub enum InterchangeError {
    /// I/O failure.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The header lacks a required column.
    #[error("{file}: line 1: missing column `{column}` (required: {required})")]
    MissingColumn {
        /// The file.
        file: String,
        /// The missing column.
        column: String,
        /// The required list.
        required: String,
    },
    /// A cell is not a finite number, or a row is short.
    #[error("{file}: line {line}, column {column} (`{name}`): {message}")]
    BadValue {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// Column name.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// The file has a header but no data rows.
    #[error("{file}: no data rows")]
    Empty {
        /// The file.
        file: String,
    },
}

/// Write rows with a header.
pub fn write_csv<'a, W: Write>(
    mut w: W,
    rows: impl IntoIterator<Item = &'a InterchangeRow>,
) -> std::io::Result<()> {
    writeln!(w, "{}", COLUMNS.join(","))?;
    for r in rows {
        let v = r.values();
        let mut first = true;
        for x in v {
            if !first {
                w.write_all(b",")?;
            }
            first = false;
            write!(w, "{x}")?;
        }
        w.write_all(b"\n")?;
    }
    w.flush()
}

/// Read an interchange CSV file.
pub fn read_csv_file(path: &Path) -> Result<Vec<InterchangeRow>, InterchangeError> {
    let file = path.display().to_string();
    let f = std::fs::File::open(path).map_err(|source| InterchangeError::Io {
        file: file.clone(),
        source,
    })?;
    read_csv(std::io::BufReader::new(f), &file)
}

/// Read interchange CSV text; `file` names the source in errors.
pub fn read_csv<R: BufRead>(r: R, file: &str) -> Result<Vec<InterchangeRow>, InterchangeError> {
    let io = |source| InterchangeError::Io {
        file: file.to_string(),
        source,
    };
    let mut lines = r.lines();
    let header = match lines.next() {
        Some(h) => h.map_err(io)?,
        None => {
            return Err(InterchangeError::Empty {
                file: file.to_string(),
            });
        }
    };
    let names: Vec<String> = header
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let mut index = [0usize; 11];
    for (i, col) in COLUMNS.iter().enumerate() {
        index[i] =
            names
                .iter()
                .position(|n| n == col)
                .ok_or_else(|| InterchangeError::MissingColumn {
                    file: file.to_string(),
                    column: (*col).to_string(),
                    required: COLUMNS.join(", "),
                })?;
    }
    let mut rows = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    for (n, line) in lines.enumerate() {
        let line_no = n + 2;
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').collect();
        let mut v = [0.0; 11];
        for (i, &ci) in index.iter().enumerate() {
            let bad = |message: String| InterchangeError::BadValue {
                file: file.to_string(),
                line: line_no,
                column: ci + 1,
                name: COLUMNS[i].to_string(),
                message,
            };
            let cell = cells
                .get(ci)
                .ok_or_else(|| bad(format!("row has only {} cells", cells.len())))?
                .trim();
            let x: f64 = cell
                .parse()
                .map_err(|_| bad(format!("`{cell}` is not a number")))?;
            if !x.is_finite() {
                return Err(bad(format!("`{cell}` is not finite")));
            }
            v[i] = x;
        }
        if v[0] <= last_t {
            return Err(InterchangeError::BadValue {
                file: file.to_string(),
                line: line_no,
                column: index[0] + 1,
                name: "t".into(),
                message: format!("time {} does not increase (previous {})", v[0], last_t),
            });
        }
        last_t = v[0];
        rows.push(InterchangeRow::from_values(v));
    }
    if rows.is_empty() {
        return Err(InterchangeError::Empty {
            file: file.to_string(),
        });
    }
    Ok(rows)
}

impl From<&crate::bench::BenchSample> for InterchangeRow {
    fn from(s: &crate::bench::BenchSample) -> Self {
        let si = &s.si;
        Self {
            t: s.t_s,
            tau2: si.tau2_meas_nm,
            q2_opt: si.q2_opt_rad,
            q1_hall: si.q1_hall_rad,
            q2_hall: si.q2_hall_rad,
            ax: si.accel_m_s2[0],
            ay: si.accel_m_s2[1],
            az: si.accel_m_s2[2],
            gx: si.gyro_rad_s[0],
            gy: si.gyro_rad_s[1],
            gz: si.gyro_rad_s[2],
        }
    }
}
