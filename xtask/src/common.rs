//! What the experiment commands share: the workspace root, the machine's load, the rewrite of a
//! generated block of a doc.

use std::path::{Path, PathBuf};

/// The workspace root (the folder above xtask).
pub(crate) fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Replaces the text between the `<!-- name -->` and `<!-- /name -->` lines of a doc.
pub(crate) fn rewrite_block(path: &Path, name: &str, text: &str) -> Result<(), String> {
    let old = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let (start, end) = (format!("<!-- {name} -->\n"), format!("<!-- /{name} -->"));
    let (Some(i), Some(j)) = (old.find(&start), old.find(&end)) else {
        return Err(format!(
            "{}: no {start:?} ... {end:?} block to rewrite",
            path.display()
        ));
    };
    let new = format!("{}{text}{}", &old[..i + start.len()], &old[j..]);
    std::fs::write(path, new).map_err(|e| format!("{}: {e}", path.display()))?;
    eprintln!("xtask: wrote {}", path.display());
    Ok(())
}

/// The 1-minute load average, as the machine's load at the start of a run ("unknown" off Linux).
pub(crate) fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "unknown".into())
}
