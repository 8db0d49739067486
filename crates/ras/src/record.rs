//! `--record FILE.rrd` on `ras run` and `ras demo`: the run's stage artefacts as a rerun
//! recording (`ras-rerun`, behind the default-on cargo feature `record`).
//!
//! A path inside `--out` is written inside the staging folder, so it is swapped in with the
//! rest of the output (and kept in OUT.partial when nodes fail); any other path is written
//! under a temporary name beside it and renamed when the run ends.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use anyhow::{bail, Context, Result};

static LAST_ARTEFACTS: AtomicUsize = AtomicUsize::new(0);

/// How many artefacts the last recording of this process received (`ras bench record`).
pub fn last_artefacts() -> usize {
    LAST_ARTEFACTS.load(Ordering::Relaxed)
}

/// What can be said of `--record PATH` before anything runs (the graph, config and inputs are
/// read after this).
pub fn check(path: &Path, out: &Path) -> Result<()> {
    if !cfg!(feature = "record") {
        bail!(
            "--record {}: this ras was built without the rerun recording writer (cargo feature \
             `record`, on by default: build without `--no-default-features` to have it)",
            path.display()
        );
    }
    let abs = std::path::absolute(path).with_context(|| format!("--record {}", path.display()))?;
    let out_abs = std::path::absolute(out).with_context(|| format!("--out {}", out.display()))?;
    if abs == out_abs || abs.is_dir() {
        bail!(
            "--record {}: give a file name (for example {}/run.rrd), not a folder",
            path.display(),
            out.display()
        );
    }
    Ok(())
}

/// Where a recording for `--out OUT` goes while the run writes `staging`.
fn place(path: &Path, out: &Path, staging: &Path) -> Result<PathBuf> {
    check(path, out)?;
    let abs = std::path::absolute(path).with_context(|| format!("--record {}", path.display()))?;
    let out_abs = std::path::absolute(out).with_context(|| format!("--out {}", out.display()))?;
    let place = match abs.strip_prefix(&out_abs) {
        Ok(rel) => staging.join(rel),
        Err(_) => abs,
    };
    if let Some(dir) = place.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(place)
}

#[cfg(feature = "record")]
pub struct Recording {
    writer: Arc<ras_rerun::RrdWriter>,
    /// The path as the user gave it (what we print).
    shown: PathBuf,
}

#[cfg(not(feature = "record"))]
pub enum Recording {}

/// Starts the recording (before any node runs).
pub fn start(path: &Path, out: &Path, staging: &Path) -> Result<Recording> {
    #[cfg(feature = "record")]
    {
        let at = place(path, out, staging)?;
        let writer = ras_rerun::RrdWriter::create(&at)
            .with_context(|| format!("--record {}", path.display()))?;
        Ok(Recording {
            writer,
            shown: path.to_path_buf(),
        })
    }
    #[cfg(not(feature = "record"))]
    {
        check(path, out)?;
        let _ = (staging, place);
        bail!("--record: built without the rerun recording writer")
    }
}

impl Recording {
    /// The value `Executor::with_recorder` takes.
    pub fn recorder(&self) -> Arc<ras_engine::Recorder> {
        #[cfg(feature = "record")]
        {
            self.writer.sink().into_recorder()
        }
        #[cfg(not(feature = "record"))]
        match *self {}
    }

    /// Flushes and renames the file into place; says where it is unless `quiet`.
    pub fn finish(self, quiet: bool) -> Result<PathBuf> {
        #[cfg(feature = "record")]
        {
            let done = self
                .writer
                .finish()
                .with_context(|| format!("finishing the recording {}", self.shown.display()))?;
            LAST_ARTEFACTS.store(done.artefacts, Ordering::Relaxed);
            if done.log_errors > 0 {
                eprintln!(
                    "warning: the recording {} misses {} logged item(s); first: {}",
                    self.shown.display(),
                    done.log_errors,
                    done.first_error.as_deref().unwrap_or("")
                );
            }
            if !quiet {
                eprintln!(
                    "recording: {} ({} artefacts, {:.1} MB); look at it with `rerun {}`",
                    self.shown.display(),
                    done.artefacts,
                    done.bytes as f64 / 1e6,
                    self.shown.display()
                );
            }
            Ok(self.shown)
        }
        #[cfg(not(feature = "record"))]
        {
            let _ = quiet;
            match self {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_inside_out_goes_to_the_staging_folder() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let staging = dir.path().join(".out.staging");
        std::fs::create_dir_all(&staging).unwrap();
        let elsewhere = dir.path().join("elsewhere/run.rrd");
        if !cfg!(feature = "record") {
            let e = place(&elsewhere, &out, &staging).unwrap_err().to_string();
            assert!(
                e.contains("built without the rerun recording writer"),
                "{e}"
            );
            return;
        }
        assert_eq!(place(&elsewhere, &out, &staging).unwrap(), elsewhere);
        assert_eq!(
            place(&out.join("rec/run.rrd"), &out, &staging).unwrap(),
            staging.join("rec/run.rrd")
        );
        assert!(staging.join("rec").is_dir());
        assert!(place(&out, &out, &staging).is_err(), "OUT itself");
        assert!(place(dir.path(), &out, &staging).is_err(), "a folder");
    }
}
