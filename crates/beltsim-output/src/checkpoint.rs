//! Checkpoints of a run under way, persisted by its worker beside the run records, and the log
//! of the run's attempts.
//!
//! `runs/run-NNNNN.ckpt` holds the kernel's [`RunCheckpoint`] (the simulation's whole mutable
//! state and the protocol's: series, blocks, snapshots, trajectory, the block under way), what
//! it belongs to (the run, the encoded model and protocol it was computed with, the build's
//! format) and the compute time behind it. It is sealed like the records
//! ([`crate::envelope`]: a format version and a CRC-32) and written atomically, so a worker
//! killed while writing one leaves the previous one. A retried attempt continues from it; the
//! kernel's continuation is exact, so the run's output is that of an uninterrupted run.
//!
//! `runs/run-NNNNN.starts.jsonl` has a line per attempt, written by each attempt before its
//! first step: where it started. The finished record carries the list
//! ([`RunRecord::attempts`](crate::record::RunRecord::attempts)).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use beltsim_physics::{Model, Protocol, RunCheckpoint, Stage};
use beltsim_study::RunSpec;
use serde::{Deserialize, Serialize};

use crate::envelope;
use crate::record::record_path;
pub use crate::record::AttemptStart;

/// Format version of the checkpoints (1: the first; 2: settling's cursor keeps the last mean
/// squared velocity, and a settling state is at settling's time step; 3: the neighbour list
/// keeps each disc's skin).
pub const CHECKPOINT_VERSION: u32 = 3;

/// The build that writes checkpoints: another version's may lay out the state differently.
pub const BUILD: &str = env!("CARGO_PKG_VERSION");

/// A run's checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    /// [`BUILD`] of the writer.
    pub build: String,
    /// The run.
    pub run: RunSpec,
    /// The model and protocol of the run, encoded ([`scene_identity`]): a checkpoint of another
    /// scene or seed does not match.
    pub scene: Vec<u8>,
    /// Wall time of the computation behind this state, summed over the attempts that made it
    /// (s).
    pub wall_time_s: f64,
    /// The kernel's state.
    pub state: RunCheckpoint,
}

/// Path of run `id`'s checkpoint in `dir`.
pub fn checkpoint_path(dir: &Path, id: u32) -> PathBuf {
    record_path(dir, id).with_extension("ckpt")
}

/// Path of run `id`'s log of attempts in `dir`.
pub fn starts_path(dir: &Path, id: u32) -> PathBuf {
    record_path(dir, id).with_extension("starts.jsonl")
}

/// What identifies a run's scene: the encoding of its model and protocol (seed included).
pub fn scene_identity(model: &Model, protocol: &Protocol) -> Result<Vec<u8>> {
    bincode::serde::encode_to_vec((model, protocol), bincode::config::standard())
        .context("encode the run's model and protocol")
}

impl Checkpoint {
    /// Run `run`'s checkpoint of `state` by this build, for the scene `scene` (from
    /// [`scene_identity`]), with `wall_time_s` of computation behind it.
    pub fn new(run: RunSpec, scene: Vec<u8>, wall_time_s: f64, state: RunCheckpoint) -> Self {
        Self {
            build: BUILD.to_string(),
            run,
            scene,
            wall_time_s,
            state,
        }
    }

    /// Where an attempt that continues from this checkpoint starts.
    pub fn start(&self) -> AttemptStart {
        AttemptStart {
            from: self.stage(),
            from_step: self.state.total_steps(),
        }
    }

    /// Write atomically over the run's previous checkpoint; returns its size in bytes.
    pub fn save(&self, dir: &Path) -> Result<usize> {
        envelope::save(
            &checkpoint_path(dir, self.run.id),
            self,
            CHECKPOINT_VERSION,
            "checkpoint",
        )
    }

    /// Read run `run`'s checkpoint: `Ok(None)` if there is none; an error naming the file and
    /// the reason if it is corrupt, of another format or build, or of another run, scene or
    /// seed (`scene` from [`scene_identity`]).
    pub fn load(dir: &Path, run: &RunSpec, scene: &[u8]) -> Result<Option<Checkpoint>> {
        let path = checkpoint_path(dir, run.id);
        let Some(c) = envelope::load::<Checkpoint>(&path, CHECKPOINT_VERSION, "checkpoint")? else {
            return Ok(None);
        };
        let name = path.display();
        if c.build != BUILD {
            bail!(
                "{name}: written by beltsim {}, this is {BUILD}: its state may be laid out otherwise",
                c.build
            );
        }
        if c.run != *run {
            bail!(
                "{name}: a checkpoint of run {} (seed {}), not of run {} (seed {})",
                c.run.id,
                c.run.seed,
                run.id,
                run.seed
            );
        }
        if c.scene != scene {
            bail!("{name}: a checkpoint of another scene or seed than the plan gives this run");
        }
        Ok(Some(c))
    }

    /// Where the state stands.
    pub fn stage(&self) -> Stage {
        self.state.stage()
    }
}

/// Append where attempt `start` began to run `id`'s log of attempts (after a line break if a
/// killed writer left its line torn).
pub fn log_start(dir: &Path, id: u32, start: &AttemptStart) -> Result<()> {
    let path = starts_path(dir, id);
    let line = serde_json::to_string(start).context("encode an attempt's start")?;
    let torn = std::fs::read(&path).is_ok_and(|b| b.last().is_some_and(|&c| c != b'\n'));
    let text = format!("{}{line}\n", if torn { "\n" } else { "" });
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).with_context(|| format!("cannot create {}", p.display()))?;
    }
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| f.write_all(text.as_bytes()).and_then(|_| f.sync_data()))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Run `id`'s log of attempts, oldest first (empty if there is none). A torn last line (a
/// worker killed while writing it) is left out.
pub fn read_starts(dir: &Path, id: u32) -> Result<Vec<AttemptStart>> {
    let path = starts_path(dir, id);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect())
}

/// Remove run `id`'s checkpoint and log of attempts (its record holds what they said).
pub fn remove(dir: &Path, id: u32) {
    for p in [checkpoint_path(dir, id), starts_path(dir, id)] {
        match std::fs::remove_file(&p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => eprintln!("warning: cannot remove {}: {e}", p.display()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use beltsim_physics::{Run, Simulation};

    /// A checkpoint of the paper's scene after one boundary, saved in a fresh folder.
    fn saved(dir: &Path) -> (Checkpoint, Vec<u8>) {
        let m = Model::paper();
        let p = Protocol::paper(&m);
        let scene = scene_identity(&m, &p).expect("identity");
        let mut run = Run::new(Simulation::new(m, p.clone()).expect("setup"));
        run.proceed(&mut |_| {}).expect("a boundary");
        let spec = RunSpec {
            id: 3,
            point: 1,
            seed: p.seed,
        };
        let c = Checkpoint::new(spec, scene.clone(), 1.5, run.checkpoint());
        c.save(dir).expect("save");
        (c, scene)
    }

    #[test]
    fn a_checkpoint_opens_for_its_run_and_is_refused_for_any_other_with_the_reason() {
        let dir = tempfile::tempdir().expect("tmp");
        let (c, scene) = saved(dir.path());
        let back = Checkpoint::load(dir.path(), &c.run, &scene)
            .expect("opens")
            .expect("present");
        assert_eq!(back.stage(), c.stage());
        assert_eq!(back.state.total_steps(), c.state.total_steps());
        assert!(back.state.total_steps() > 0);
        assert_eq!(back.wall_time_s, 1.5);

        let refused = |run: &RunSpec, scene: &[u8]| {
            format!(
                "{:#}",
                Checkpoint::load(dir.path(), run, scene).expect_err("refused")
            )
        };
        let other_seed = RunSpec {
            seed: c.run.seed + 1,
            ..c.run.clone()
        };
        let why = refused(&other_seed, &scene);
        assert!(
            why.contains("a checkpoint of run 3 (seed 1), not of run 3 (seed 2)"),
            "{why}"
        );
        let mut other_scene = scene.clone();
        other_scene[0] ^= 1;
        let why = refused(&c.run, &other_scene);
        assert!(why.contains("another scene or seed"), "{why}");

        // Another build's.
        let mut old = c.clone();
        old.build = "0.0.1".into();
        old.save(dir.path()).expect("save");
        let why = refused(&c.run, &scene);
        assert!(why.contains("written by beltsim 0.0.1"), "{why}");

        // A flipped bit, and a torn file.
        c.save(dir.path()).expect("save");
        let path = checkpoint_path(dir.path(), 3);
        let mut bytes = std::fs::read(&path).expect("read");
        let k = bytes.len() - 100;
        bytes[k] ^= 0x10;
        std::fs::write(&path, &bytes).expect("write");
        assert!(refused(&c.run, &scene).contains("a corrupt checkpoint (checksum"));
        std::fs::write(&path, &bytes[..bytes.len() / 3]).expect("write");
        assert!(refused(&c.run, &scene).contains("a corrupt checkpoint"));
        // No checkpoint at all is no error.
        std::fs::remove_file(&path).expect("remove");
        assert!(Checkpoint::load(dir.path(), &c.run, &scene)
            .expect("none")
            .is_none());
    }

    #[test]
    fn the_log_of_attempts_reads_back_and_skips_a_torn_line() {
        let dir = tempfile::tempdir().expect("tmp");
        let later = AttemptStart {
            from: Stage::Shaking { cycle: 12 },
            from_step: 64_000,
        };
        log_start(dir.path(), 7, &AttemptStart::FRESH).expect("log");
        log_start(dir.path(), 7, &later).expect("log");
        let path = starts_path(dir.path(), 7);
        let mut text = std::fs::read_to_string(&path).expect("read");
        text.push_str("{\"from\":{\"sha");
        std::fs::write(&path, text).expect("tear");
        assert_eq!(
            read_starts(dir.path(), 7).expect("read"),
            vec![AttemptStart::FRESH, later]
        );
        // The next attempt's line starts on a line of its own.
        log_start(dir.path(), 7, &later).expect("log");
        assert_eq!(read_starts(dir.path(), 7).expect("read").len(), 3);
        assert_eq!(later.to_string(), "from shaking cycle 12 (step 64000)");
        assert!(read_starts(dir.path(), 8).expect("none").is_empty());
    }
}
