//! What the tools show and write: progress bars with an ETA, lines printed above them,
//! the folders of output files, files written whole or not at all.

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// A progress bar with an ETA on stderr (hidden when stderr is not a terminal).
pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({per_sec}, ETA {eta})") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}

/// A line of output above a progress bar (plain stdout when the bar is hidden, as in tests and pipes).
pub fn say(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        println!("{line}");
    } else {
        bar.println(line);
    }
}

pub fn create_parent(path: &Path) -> Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
        }
        _ => Ok(()),
    }
}

/// Check before a long job that `path` can be written as a file: not a folder, its folder
/// made, and a file there can be opened for writing (the plots' own errors would come
/// after the job, and with the drawing library's debug text). Leaves no file behind.
pub fn writable(path: &Path) -> Result<()> {
    if path.is_dir() {
        bail!("{} is a folder, not a file to write", path.display());
    }
    create_parent(path)?;
    let existed = path.exists();
    std::fs::OpenOptions::new().append(true).create(true).open(path).with_context(|| format!("cannot write {}", path.display()))?;
    if !existed {
        std::fs::remove_file(path).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// Write `path` whole or not at all: `write` fills `path.partial` beside it, which then
/// replaces `path`. A folder at `path` is refused before anything is written, and the
/// partial file is removed when writing or moving it fails.
pub fn write_whole(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    if path.is_dir() {
        bail!("{} is a folder, not a file to write", path.display());
    }
    let Some(name) = path.file_name() else { bail!("{} names no file to write", path.display()) };
    let tmp = path.with_file_name(format!("{}.partial", name.to_string_lossy()));
    let done = write(&tmp).and_then(|_| std::fs::rename(&tmp, path).with_context(|| format!("cannot move {} to {}", tmp.display(), path.display())));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_written_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        write_whole(&path, |tmp| Ok(std::fs::write(tmp, b"old")?)).unwrap();
        // A writer that fails leaves the file before it and no partial one.
        assert!(write_whole(&path, |tmp| {
            std::fs::write(tmp, b"half")?;
            bail!("the writer failed")
        })
        .is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        let names = |d: &Path| std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect::<Vec<_>>();
        assert_eq!(names(dir.path()), ["t.safetensors"]);
        // A folder is refused before anything is written.
        let err = write_whole(dir.path(), |_| panic!("nothing is written")).unwrap_err();
        assert!(err.to_string().contains("is a folder"), "{err}");
        assert!(writable(dir.path()).is_err());
        assert_eq!(names(dir.path()), ["t.safetensors"]);
        // A file that can be written is checked without leaving one behind.
        writable(&dir.path().join("sub/p.png")).unwrap();
        assert!(!dir.path().join("sub/p.png").exists());
        assert!(writable(&path.join("p.png")).is_err(), "under a file");
    }
}
