//! Shared support for tests that need an independent peer (Python packages in the test venv).
//!
//! [`python`] returns the interpreter of the pinned test venv. It uses `$LEG_PYTHON` when set (the test
//! script sets it), otherwise runs `scripts/setup-test-env.sh`, which installs the venv idempotently.
//! It panics — failing the test — when the peer cannot be set up: such tests never skip silently.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Path of the test venv's Python interpreter, setting the venv up if needed.
pub fn python() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        if let Some(p) = std::env::var_os("LEG_PYTHON") {
            return PathBuf::from(p);
        }
        let script = workspace_root().join("scripts/setup-test-env.sh");
        let out = Command::new("bash")
            .arg(&script)
            .output()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
        assert!(
            out.status.success(),
            "the Python test peer could not be set up ({}):\n{}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        let last = stdout.lines().last().unwrap_or_default().trim().to_string();
        assert!(!last.is_empty(), "setup script printed no interpreter path");
        PathBuf::from(last)
    })
    .clone()
}

/// Run a Python script from `tests/python/` with arguments; panics with its stderr on failure and
/// returns its stdout.
pub fn run_python(script: &str, args: &[&str]) -> String {
    let path = workspace_root().join("tests/python").join(script);
    let out = Command::new(python())
        .arg(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", path.display()));
    assert!(
        out.status.success(),
        "{} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        path.display(),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}
