//! Output files that are never replaced unless asked: the one place every writer of the workspace
//! (`leg run`, `sim`, `import`, `export`, `recover`, `identify`, `discrepancy`, `estimate`, `study`,
//! `excite design`, `legd`) checks and creates what it writes.
//!
//! * [`check_new_output`] — called up front, before any device is opened or any long computation:
//!   an existing file (or symbolic link, dangling or not) is refused unless `overwrite` was asked.
//! * [`check_new_recording`] — the same for a recording, whose `NAME.tmp` must not exist either (it
//!   is a recording in progress, or one a crash left for `leg recover`: never clobbered, not even
//!   with `overwrite`).
//! * [`create_exclusive`] — a file created with `O_CREAT | O_EXCL` (the `.tmp` of a recording), so
//!   two writers can never write one file.
//! * [`persist`] — the final rename of a `.tmp` that does not replace an existing file unless
//!   `overwrite` was asked; a recording whose final name was taken meanwhile is kept under its
//!   `.tmp` name and the error says so.
//! * [`write_new`] and [`create_new`] — small outputs (JSON, HTML, URDF, TOML, CSV) written
//!   directly to their name, exclusively unless `overwrite`.
//!
//! The errors name the file and say what to do (`--overwrite`, or another name), as rosbag2 does
//! for an existing output.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an output file cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output exists and replacing it was not asked for.
    #[error("{} already exists; pass --overwrite to replace it, or choose another name", path.display())]
    Exists {
        /// The output.
        path: PathBuf,
    },
    /// The output exists and is not a regular file (a directory, a device): never replaced.
    #[error("{} exists and is not a regular file; choose another name", path.display())]
    NotAFile {
        /// The output.
        path: PathBuf,
    },
    /// The recording's temporary file exists: a recording to the same name is in progress, or a
    /// crashed one left it (never replaced, not even with `--overwrite`).
    #[error(
        "{} exists: a recording to {} is in progress, or a crash left it (`leg recover` it, or move it away); choose another name",
        tmp.display(),
        path.display()
    )]
    InProgress {
        /// The final name asked for.
        path: PathBuf,
        /// Its temporary file.
        tmp: PathBuf,
    },
    /// The final name was taken by another file while the output was being written; the output is
    /// kept under its temporary name.
    #[error(
        "{} appeared while this output was written and was not replaced; the finished file is kept as {} (rename it yourself)",
        path.display(),
        kept.display()
    )]
    Taken {
        /// The final name asked for.
        path: PathBuf,
        /// Where the finished output is.
        kept: PathBuf,
    },
    /// The finished output could not be renamed to its final name; it is kept under its
    /// temporary name.
    #[error(
        "renaming {} to {}: {source}; the finished file is kept as {}",
        kept.display(),
        path.display(),
        kept.display()
    )]
    NotRenamed {
        /// The final name asked for.
        path: PathBuf,
        /// Where the finished output is.
        kept: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Another file-system failure.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

impl OutputError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Refuse `path` if something is there, unless `overwrite` (and then only a regular file, or a
/// symbolic link, which a rename replaces itself rather than what it points to). A dangling
/// symbolic link counts as existing: an exclusive create would fail on it too.
pub fn check_new_output(path: &Path, overwrite: bool) -> Result<(), OutputError> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(OutputError::io(path, e)),
        Ok(m) if !(m.is_file() || m.file_type().is_symlink()) => Err(OutputError::NotAFile {
            path: path.to_path_buf(),
        }),
        Ok(_) if overwrite => Ok(()),
        Ok(_) => Err(OutputError::Exists {
            path: path.to_path_buf(),
        }),
    }
}

/// The temporary name a recording to `path` is written under: `path` + `.tmp`.
pub fn temp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(".tmp");
    PathBuf::from(s)
}

/// [`check_new_output`] for a recording written as [`temp_path`]`(path)` and renamed to `path`:
/// the temporary file must not exist either, whatever `overwrite` says.
pub fn check_new_recording(path: &Path, overwrite: bool) -> Result<(), OutputError> {
    check_new_output(path, overwrite)?;
    let tmp = temp_path(path);
    match std::fs::symlink_metadata(&tmp) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(OutputError::io(&tmp, e)),
        Ok(_) => Err(OutputError::InProgress {
            path: path.to_path_buf(),
            tmp,
        }),
    }
}

/// Create `tmp`, the temporary file of the output `path`, exclusively (`O_CREAT | O_EXCL`: it fails
/// if anything, a symbolic link included, is at `tmp`), so that two writers never share one file.
pub fn create_exclusive(path: &Path, tmp: &Path) -> Result<File, OutputError> {
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(tmp)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => OutputError::InProgress {
                path: path.to_path_buf(),
                tmp: tmp.to_path_buf(),
            },
            _ => OutputError::io(tmp, e),
        })
}

/// Open `path` for writing: exclusively (refusing an existing file) unless `overwrite`, which
/// truncates a file that is there.
pub fn create_new(path: &Path, overwrite: bool) -> Result<File, OutputError> {
    if overwrite {
        check_new_output(path, true)?;
        return File::create(path).map_err(|e| OutputError::io(path, e));
    }
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => OutputError::Exists {
                path: path.to_path_buf(),
            },
            _ => OutputError::io(path, e),
        })
}

/// Write `contents` to `path`, refusing an existing file unless `overwrite` (see [`create_new`]).
/// A file this call created and could not write completely is removed again.
pub fn write_new(
    path: &Path,
    contents: impl AsRef<[u8]>,
    overwrite: bool,
) -> Result<(), OutputError> {
    let mut f = create_new(path, overwrite)?;
    let written = f.write_all(contents.as_ref()).and_then(|()| f.sync_all());
    if let Err(e) = written {
        drop(f);
        if !overwrite {
            let _ = std::fs::remove_file(path);
        }
        return Err(OutputError::io(path, e));
    }
    Ok(())
}

/// Rename the finished `tmp` to `path`. With `overwrite` an existing `path` is replaced
/// (`rename(2)`); without it the rename fails if `path` exists, atomically: a file that appeared
/// there meanwhile (another writer, a user) is never replaced, and `tmp` is kept
/// ([`OutputError::Taken`]).
///
/// Why `renameat2(RENAME_NOREPLACE)`: it is the one atomic "rename unless the target exists" on
/// Linux (a check followed by `rename` leaves a window in which a new file would be replaced). On a
/// file system that does not support the flag (`EINVAL`; `ENOSYS` on very old kernels) it falls
/// back to `link(2)` + `unlink(2)` of `tmp`, which is just as safe (`link` fails with `EEXIST` and
/// never replaces) but needs hard links; on other systems the fallback is the only way.
pub fn persist(tmp: &Path, path: &Path, overwrite: bool) -> Result<(), OutputError> {
    let not_renamed = |source| OutputError::NotRenamed {
        path: path.to_path_buf(),
        kept: tmp.to_path_buf(),
        source,
    };
    let taken = || OutputError::Taken {
        path: path.to_path_buf(),
        kept: tmp.to_path_buf(),
    };
    if overwrite {
        return std::fs::rename(tmp, path).map_err(not_renamed);
    }
    match rename_noreplace(tmp, path) {
        Ok(()) => return Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Err(taken()),
        Err(e) if !matches!(e.raw_os_error(), Some(libc::EINVAL | libc::ENOSYS)) => {
            return Err(not_renamed(e));
        }
        Err(_) => {}
    }
    match std::fs::hard_link(tmp, path) {
        Ok(()) => std::fs::remove_file(tmp).map_err(|e| OutputError::io(tmp, e)),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(taken()),
        Err(e) => Err(not_renamed(e)),
    }
}

#[cfg(any(target_os = "linux", target_os = "android"))]
fn rename_noreplace(from: &Path, to: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        CString::new(p.as_os_str().as_bytes())
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "NUL in path"))
    };
    let (from, to) = (c(from)?, c(to)?);
    // SAFETY: both pointers are to NUL-terminated strings that outlive the call; AT_FDCWD makes
    // relative paths relative to the working directory, as `rename(2)` does; renameat2 reads only
    // the two strings and has no other preconditions.
    let rc = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            from.as_ptr(),
            libc::AT_FDCWD,
            to.as_ptr(),
            libc::RENAME_NOREPLACE as _,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(any(target_os = "linux", target_os = "android")))]
fn rename_noreplace(_from: &Path, _to: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from_raw_os_error(libc::ENOSYS))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_existing_output_is_refused_unless_overwrite() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.json");
        check_new_output(&p, false).unwrap();
        std::fs::write(&p, "old").unwrap();
        let e = check_new_output(&p, false).unwrap_err();
        assert!(matches!(e, OutputError::Exists { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains(&p.display().to_string()) && msg.contains("--overwrite"),
            "{msg}"
        );
        check_new_output(&p, true).unwrap();
        // A directory is never an output, a dangling link is something that exists.
        let e = check_new_output(dir.path(), true).unwrap_err();
        assert!(matches!(e, OutputError::NotAFile { .. }), "{e}");
        let link = dir.path().join("dangling");
        std::os::unix::fs::symlink(dir.path().join("nowhere"), &link).unwrap();
        assert!(matches!(
            check_new_output(&link, false),
            Err(OutputError::Exists { .. })
        ));
    }

    #[test]
    fn write_new_refuses_an_existing_file_and_keeps_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.html");
        write_new(&p, "first", false).unwrap();
        let e = write_new(&p, "second", false).unwrap_err();
        assert!(matches!(e, OutputError::Exists { .. }), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "first");
        write_new(&p, "third", true).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "third");
    }

    #[test]
    fn a_second_exclusive_writer_of_one_tmp_fails() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.mcap");
        let tmp = dir.path().join("s.mcap.tmp");
        let mut first = create_exclusive(&p, &tmp).unwrap();
        first.write_all(b"one").unwrap();
        let e = create_exclusive(&p, &tmp).unwrap_err();
        assert!(matches!(e, OutputError::InProgress { .. }), "{e}");
        assert!(e.to_string().contains(&tmp.display().to_string()), "{e}");
        drop(first);
        assert_eq!(std::fs::read(&tmp).unwrap(), b"one");
        // Not even overwrite replaces a tmp.
        assert_eq!(temp_path(&p), tmp);
        assert!(matches!(
            check_new_recording(&p, true),
            Err(OutputError::InProgress { .. })
        ));
    }

    #[test]
    fn persist_does_not_replace_a_file_that_appeared_and_keeps_the_tmp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.mcap");
        let tmp = dir.path().join("s.mcap.tmp");
        std::fs::write(&tmp, "new recording").unwrap();
        std::fs::write(&p, "someone else's").unwrap();
        let e = persist(&tmp, &p, false).unwrap_err();
        assert!(matches!(e, OutputError::Taken { .. }), "{e}");
        assert!(e.to_string().contains(&tmp.display().to_string()), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "someone else's");
        assert_eq!(std::fs::read_to_string(&tmp).unwrap(), "new recording");
        // Asked to, it replaces.
        persist(&tmp, &p, true).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new recording");
        assert!(!tmp.exists());
        // Free name: renamed.
        let q = dir.path().join("t.mcap");
        std::fs::write(&tmp, "x").unwrap();
        persist(&tmp, &q, false).unwrap();
        assert!(q.exists() && !tmp.exists());
    }
}
