//! Where `legd` writes a recording: only inside its `--output-dir`.
//!
//! `legd` typically runs as root (SCHED_FIFO, `mlockall`), and its recordings are the lab's raw data,
//! so a client's `"output"` is a name below the output directory, never a path anywhere on the
//! machine: [`resolve`] refuses an absolute path, any `..` component, an existing ancestor that
//! (through a symbolic link) leads out of the directory, a symbolic link as the file itself, and an
//! existing file (unless the request asks to `overwrite` it) or its `.tmp` (a recording in progress
//! or a crashed one's, always). All of it happens in the answer to the request, before any device is
//! opened; missing directories below the output directory are created only once every existing
//! ancestor has been checked.

use std::path::{Component, Path, PathBuf};

use leg_recorder::output::check_new_recording;

/// The recording a run request names (`requested`; `default_name` when it names none), resolved
/// below the output directory `dir` (which must exist), with the missing directories on the way
/// created. Returns the absolute path to record to, or the message of the error answer.
pub fn resolve(
    dir: &Path,
    requested: Option<&Path>,
    default_name: &str,
    overwrite: bool,
) -> Result<PathBuf, String> {
    let rel = requested.map_or_else(|| PathBuf::from(default_name), Path::to_path_buf);
    let root = dir
        .canonicalize()
        .map_err(|e| format!("output directory {}: {e}", dir.display()))?;
    let refuse = |why: &str| {
        format!(
            "output {}: {why}; legd writes only below its output directory {} (--output-dir): name a \
             file or a relative path below it",
            rel.display(),
            root.display()
        )
    };
    let mut parts = Vec::new();
    for c in rel.components() {
        match c {
            Component::Normal(p) => parts.push(p),
            Component::CurDir => {}
            Component::ParentDir => return Err(refuse("`..` is refused")),
            Component::RootDir | Component::Prefix(_) => {
                return Err(refuse("an absolute path is refused"));
            }
        }
    }
    let Some((file, parents)) = parts.split_last() else {
        return Err(refuse("no file name"));
    };
    // Every ancestor that exists must be a directory that, symbolic links followed, stays inside.
    let inside = |p: &Path| -> Result<(), String> {
        let real = p
            .canonicalize()
            .map_err(|e| refuse(&format!("{}: {e}", p.display())))?;
        if !real.starts_with(&root) {
            return Err(refuse(&format!(
                "{} leads out of the output directory (to {})",
                p.display(),
                real.display()
            )));
        }
        if !real.is_dir() {
            return Err(refuse(&format!("{} is not a directory", p.display())));
        }
        Ok(())
    };
    let mut parent = root.clone();
    let mut missing = false;
    for p in parents {
        parent.push(p);
        if !missing {
            match std::fs::symlink_metadata(&parent) {
                Ok(_) => inside(&parent)?,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => missing = true,
                Err(e) => return Err(refuse(&format!("{}: {e}", parent.display()))),
            }
        }
    }
    if missing {
        std::fs::create_dir_all(&parent)
            .map_err(|e| format!("creating {}: {e}", parent.display()))?;
        // Checked again now that it exists (an ancestor replaced meanwhile would show here).
        inside(&parent)?;
    }
    let target = parent.join(file);
    if std::fs::symlink_metadata(&target).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(refuse(&format!(
            "{} is a symbolic link (refused)",
            target.display()
        )));
    }
    check_new_recording(&target, overwrite).map_err(|e| e.to_string())?;
    Ok(target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_new_names_below_the_output_directory_are_accepted() {
        let base = tempfile::tempdir().unwrap();
        let dir = base.path().join("sessions");
        std::fs::create_dir(&dir).unwrap();
        let root = dir.canonicalize().unwrap();
        let ok = |p: &str| resolve(&dir, Some(Path::new(p)), "d.mcap", false);
        assert_eq!(ok("a.mcap").unwrap(), root.join("a.mcap"));
        assert_eq!(ok("./b/c/d.mcap").unwrap(), root.join("b/c/d.mcap"));
        assert!(root.join("b/c").is_dir());
        assert_eq!(
            resolve(&dir, None, "d.mcap", false).unwrap(),
            root.join("d.mcap")
        );
        let outside = base.path().join("x.mcap");
        for (p, says) in [
            (outside.to_str().unwrap(), "absolute"),
            ("../x.mcap", "`..`"),
            ("b/../../x.mcap", "`..`"),
            ("", "no file name"),
        ] {
            let e = ok(p).unwrap_err();
            assert!(e.contains(says) && e.contains("--output-dir"), "{p}: {e}");
        }
        assert!(resolve(&dir, None, "../x.mcap", false).is_err());
        // A symbolic link that leads out, as an ancestor or as the file.
        std::os::unix::fs::symlink(base.path(), dir.join("out")).unwrap();
        let e = ok("out/x.mcap").unwrap_err();
        assert!(e.contains("leads out"), "{e}");
        assert!(!outside.exists());
        std::os::unix::fs::symlink(&outside, dir.join("link.mcap")).unwrap();
        let e = resolve(&dir, Some(Path::new("link.mcap")), "", true).unwrap_err();
        assert!(e.contains("symbolic link"), "{e}");
        // A link that stays inside is followed.
        std::os::unix::fs::symlink(root.join("b"), dir.join("in")).unwrap();
        assert!(ok("in/y.mcap").is_ok());
        // An existing file: refused unless overwrite; its tmp always.
        std::fs::write(root.join("a.mcap"), "data").unwrap();
        let e = ok("a.mcap").unwrap_err();
        assert!(
            e.contains("already exists") && e.contains("--overwrite"),
            "{e}"
        );
        assert!(resolve(&dir, Some(Path::new("a.mcap")), "", true).is_ok());
        std::fs::write(root.join("a.mcap.tmp"), "").unwrap();
        assert!(resolve(&dir, Some(Path::new("a.mcap")), "", true).is_err());
        assert_eq!(
            std::fs::read_to_string(root.join("a.mcap")).unwrap(),
            "data"
        );
    }
}
