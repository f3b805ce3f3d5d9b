//! The one place a session is opened for analysis: an MCAP recording (decoded, then aligned onto a
//! uniform grid at the bench rate) or an interchange CSV (already on a grid), as interchange rows
//! with the rig the session carries.

use std::path::Path;

use leg_estimator::RigConfig;
use leg_estimator::interchange::{InterchangeRow, read_csv_file};

use crate::align::{GapReport, align};
use crate::error::RecorderError;
use crate::memory::{CSV_MEMORY_PER_BYTE, ensure_fits_in_memory};
use crate::reader::Session;

/// Grid rate MCAP sessions are aligned onto [Hz] (the bench's control rate).
pub const MCAP_GRID_HZ: f64 = 1000.0;

/// A session as rows on a uniform grid.
#[derive(Debug, Clone)]
pub struct LoadedSession {
    /// One row per grid instant.
    pub rows: Vec<InterchangeRow>,
    /// The rig recorded in the session (MCAP); `None` for a CSV, which carries none.
    pub rig: Option<RigConfig>,
    /// The streams' gaps on the grid (MCAP); `None` for a CSV.
    pub gaps: Option<GapReport>,
}

impl LoadedSession {
    /// A warning when grid points fall in stream gaps (`None`: clean, or a CSV).
    pub fn gap_warning(&self, path: &Path) -> Option<String> {
        let g = self.gaps.as_ref().filter(|g| !g.is_clean())?;
        Some(format!(
            "{}: {} of {} grid points fall in stream gaps (see `leg inspect`)",
            path.display(),
            g.grid_points_in_gaps,
            g.grid_points
        ))
    }
}

/// Load the session at `path` by its extension: `.mcap` (aligned at [`MCAP_GRID_HZ`]) or `.csv`.
/// A file too large for the memory available is refused before it is read
/// ([`ensure_fits_in_memory`]).
pub fn load_session(path: &Path) -> Result<LoadedSession, RecorderError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "csv" => Ok(LoadedSession {
            rows: {
                ensure_fits_in_memory(path, CSV_MEMORY_PER_BYTE)?;
                read_csv_file(path)?
            },
            rig: None,
            gaps: None,
        }),
        "mcap" => {
            let session = Session::load(path)?;
            let aligned = align(&session, MCAP_GRID_HZ)?;
            Ok(LoadedSession {
                rows: aligned.rows,
                rig: Some(aligned.rig),
                gaps: Some(aligned.gaps),
            })
        }
        _ => Err(RecorderError::UnsupportedFormat {
            path: path.to_path_buf(),
        }),
    }
}
