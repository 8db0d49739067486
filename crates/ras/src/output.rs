//! The output folder of a run, written as a unit.
//!
//! A run writes into a staging folder beside `-o OUT` (`.OUT.ras-staging-PID`) and swaps it in
//! by rename when everything is written, so `OUT` is at every instant either the previous
//! complete output or the new complete one: a killed or failed run leaves the old output
//! untouched (or none), never a mix, and a second run into the same `OUT` leaves no stale files
//! of the first. The swap is one `renameat2(RENAME_EXCHANGE)` on Linux; where the filesystem
//! refuses it, two renames (a crash between them leaves the old output beside `OUT` under
//! `.OUT.ras-old-PID`, never a half-written `OUT`).
//!
//! Before anything runs, the folder is checked: it must not be, contain or lie inside any
//! input, it must be writable, and an existing `OUT` must be an earlier ras output (it holds
//! `run.json`) or empty, because the swap replaces it whole.

use std::path::{Component, Path, PathBuf};

use anyhow::{bail, Context, Result};

/// Marks a folder as something ras wrote, so that replacing it loses nothing of the user's.
const MARKER: &str = "run.json";

pub struct OutputDir {
    dest: PathBuf,
    staging: PathBuf,
    committed: bool,
}

impl OutputDir {
    /// Checks `dest` against the inputs and creates the staging folder. `inputs` are paths the
    /// run reads (graph inputs, ground truth); none may overlap the output.
    pub fn prepare(dest: &Path, inputs: &[PathBuf]) -> Result<OutputDir> {
        refuse_overlap(dest, inputs, "--out")?;
        if dest.exists() {
            if !dest.is_dir() {
                bail!(
                    "--out {}: exists and is not a folder; choose another output folder",
                    dest.display()
                );
            }
            let non_empty = std::fs::read_dir(dest)
                .with_context(|| format!("--out {}: cannot read it", dest.display()))?
                .next()
                .is_some();
            if non_empty && !dest.join(MARKER).exists() {
                bail!(
                    "--out {}: exists, is not empty and is not a ras output (no {MARKER}); a run \
                     replaces its output folder whole, so choose a new or empty folder",
                    dest.display()
                );
            }
        }
        let parent = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).with_context(|| {
            format!(
                "--out {}: cannot create its parent folder {}",
                dest.display(),
                parent.display()
            )
        })?;
        let name = dest
            .file_name()
            .and_then(|n| n.to_str())
            .context("--out needs a folder name")?;
        remove_leftovers(&parent, name);
        let staging = parent.join(format!(".{name}.ras-staging-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&staging);
        std::fs::create_dir(&staging).with_context(|| {
            format!(
                "--out {}: the folder {} is not writable",
                dest.display(),
                parent.display()
            )
        })?;
        Ok(OutputDir {
            dest: dest.to_path_buf(),
            staging,
            committed: false,
        })
    }

    /// Where the run writes its files until [`OutputDir::commit`].
    pub fn staging(&self) -> &Path {
        &self.staging
    }

    /// Keeps what a failed run produced as `dest.partial` (replacing an older one), beside and
    /// never instead of the last complete output, so it cannot be mistaken for one.
    pub fn keep_partial(mut self) -> Result<PathBuf> {
        let partial = self.dest.with_file_name(format!(
            "{}.partial",
            self.dest
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or("out")
        ));
        if partial.exists() {
            std::fs::remove_dir_all(&partial)
                .with_context(|| format!("removing the older {}", partial.display()))?;
        }
        std::fs::rename(&self.staging, &partial)
            .with_context(|| format!("keeping the partial output as {}", partial.display()))?;
        self.committed = true;
        Ok(partial)
    }

    /// Swaps the staging folder in as `dest`; the previous output is removed after the swap.
    pub fn commit(mut self) -> Result<()> {
        let old = self.staging.with_file_name(
            self.staging
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .replace(".ras-staging-", ".ras-old-"),
        );
        if self.dest.exists() {
            if exchange(&self.staging, &self.dest).is_ok() {
                // `staging` now holds the previous output.
                std::fs::remove_dir_all(&self.staging).with_context(|| {
                    format!("removing the previous output {}", self.staging.display())
                })?;
            } else {
                std::fs::rename(&self.dest, &old)
                    .with_context(|| format!("moving the old {} aside", self.dest.display()))?;
                std::fs::rename(&self.staging, &self.dest)
                    .with_context(|| format!("moving the new {} in", self.dest.display()))?;
                let _ = std::fs::remove_dir_all(&old);
            }
        } else {
            std::fs::rename(&self.staging, &self.dest)
                .with_context(|| format!("moving the new {} in", self.dest.display()))?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Staging and old folders of runs into the same output whose process is gone (killed with
/// SIGKILL, or the machine went down): they are never a complete output, so they go.
fn remove_leftovers(parent: &Path, name: &str) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(file) = file.to_str() else { continue };
        let pid = [".ras-staging-", ".ras-old-"].iter().find_map(|tag| {
            file.strip_prefix(&format!(".{name}{tag}"))
                .and_then(|p| p.parse::<u32>().ok())
        });
        if let Some(pid) = pid {
            if pid != std::process::id() && !process_alive(pid) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true // be conservative: never remove a folder a live run may own
    }
}

#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let ca = CString::new(a.as_os_str().as_bytes())?;
    let cb = CString::new(b.as_os_str().as_bytes())?;
    // SAFETY: both paths are valid NUL-terminated strings for the duration of the call.
    let r = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> std::io::Result<()> {
    Err(std::io::Error::other("no atomic exchange on this platform"))
}

/// The absolute, symlink-free form of `p`, also when `p` (or its tail) does not exist yet.
pub fn absolute(p: &Path) -> PathBuf {
    let p = if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(p)
    };
    let mut existing = p.as_path();
    let mut tail: Vec<&std::ffi::OsStr> = Vec::new();
    loop {
        if let Ok(c) = std::fs::canonicalize(existing) {
            let mut out = c;
            for t in tail.iter().rev() {
                out.push(t);
            }
            return normalise(&out);
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                tail.push(name);
                existing = parent;
            }
            _ => return normalise(&p),
        }
    }
}

fn normalise(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// Refuses an output path that is, contains or lies inside one of `inputs`: writing there
/// would overwrite what the user gave.
pub fn refuse_overlap(out: &Path, inputs: &[PathBuf], flag: &str) -> Result<()> {
    let o = absolute(out);
    for input in inputs {
        let i = absolute(input);
        let what = if o == i {
            "is"
        } else if o.starts_with(&i) {
            "is inside"
        } else if i.starts_with(&o) {
            "contains"
        } else {
            continue;
        };
        bail!(
            "{flag} {}: refusing to write there, it {what} the input {}; nothing you give as input \
             is ever overwritten, so choose another folder",
            out.display(),
            input.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_is_found_through_dots_and_missing_tails() {
        let t = tempfile::tempdir().unwrap();
        let scene = t.path().join("scene");
        std::fs::create_dir_all(scene.join("gt")).unwrap();
        let inputs = [scene.clone()];
        for bad in [
            scene.clone(),
            scene.join("gt"),
            scene.join("new/deeper"),
            scene.join("gt/../x"),
            t.path().to_path_buf(),
        ] {
            assert!(refuse_overlap(&bad, &inputs, "--out").is_err(), "{bad:?}");
        }
        assert!(refuse_overlap(&t.path().join("out"), &inputs, "--out").is_ok());
        assert!(refuse_overlap(&t.path().join("scene2"), &inputs, "--out").is_ok());
    }

    #[test]
    fn commit_replaces_the_old_output_whole() {
        let t = tempfile::tempdir().unwrap();
        let dest = t.path().join("out");
        for (run, files) in [(1, vec!["a.glb", "b.glb"]), (2, vec!["a.glb"])] {
            let o = OutputDir::prepare(&dest, &[]).unwrap();
            for f in &files {
                std::fs::write(o.staging().join(f), format!("run {run}")).unwrap();
            }
            std::fs::write(o.staging().join(MARKER), "{}").unwrap();
            o.commit().unwrap();
        }
        assert!(!dest.join("b.glb").exists(), "stale file of the first run");
        assert_eq!(
            std::fs::read_to_string(dest.join("a.glb")).unwrap(),
            "run 2"
        );
        let leftovers: Vec<_> = std::fs::read_dir(t.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(leftovers, vec![std::ffi::OsString::from("out")]);
    }

    #[test]
    fn an_uncommitted_run_leaves_the_old_output_and_no_staging() {
        let t = tempfile::tempdir().unwrap();
        let dest = t.path().join("out");
        std::fs::create_dir(&dest).unwrap();
        std::fs::write(dest.join(MARKER), "old").unwrap();
        {
            let o = OutputDir::prepare(&dest, &[]).unwrap();
            std::fs::write(o.staging().join("half.glb"), "x").unwrap();
        }
        assert_eq!(std::fs::read_to_string(dest.join(MARKER)).unwrap(), "old");
        assert_eq!(std::fs::read_dir(t.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_foreign_non_empty_folder_is_not_replaced() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("thesis.tex"), "years of work").unwrap();
        let e = OutputDir::prepare(t.path(), &[]).err().unwrap().to_string();
        assert!(e.contains("not a ras output"), "{e}");
    }
}
