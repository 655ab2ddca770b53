//! Running the scenes of a plan: in parallel, skipping completed ones, each written atomically.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::layout::DatasetLayout;
use crate::shard::Shard;
use crate::DatasetError;

/// What happened to one scene of the shard.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SceneOutcome {
    /// Generated in this run.
    Generated,
    /// Already complete on disk.
    Skipped,
    /// Not started because another scene failed first.
    NotStarted,
    /// Left alone: another live process holds its lock and is generating it.
    Busy,
}

/// The outcome of every scene this shard owns, in plan order.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    /// `(scene id, outcome)`.
    pub scenes: Vec<(String, SceneOutcome)>,
}

impl RunReport {
    /// Number of scenes with `outcome`.
    pub fn count(&self, outcome: SceneOutcome) -> usize {
        self.scenes.iter().filter(|s| s.1 == outcome).count()
    }
}

/// Generates every scene of `ids` (index = position) that `shard` owns and that is not yet
/// complete, calling `make(index, id, partial_dir)` to write its files.
///
/// Scenes run concurrently on `workers` plain threads, each taking the next scene of the plan;
/// the work inside a scene (physics, rendering) uses the global rayon pool. Scene workers are
/// deliberately not rayon workers: Rapier's parallel step blocks its caller on a channel until
/// a task it spawned on the pool finishes, and with every pool thread blocked that way the
/// task never runs. When one scene fails, scenes not yet started are left alone (a full disk
/// should not be hammered), the ones in flight finish, and the first failure in plan order is
/// returned; every completed scene stays intact.
pub fn run_scenes<F>(
    layout: &DatasetLayout,
    ids: &[String],
    shard: Shard,
    workers: usize,
    make: F,
) -> Result<RunReport, DatasetError>
where
    F: Fn(u64, &str, &Path) -> Result<(), String> + Sync,
{
    layout.prepare()?;
    let failed = AtomicBool::new(false);
    let first_error: Mutex<Option<(u64, DatasetError)>> = Mutex::new(None);
    let owned: Vec<(u64, &String)> = ids
        .iter()
        .enumerate()
        .map(|(i, id)| (i as u64, id))
        .filter(|(i, _)| shard.owns(*i))
        .collect();
    let outcomes: Vec<Mutex<SceneOutcome>> = owned
        .iter()
        .map(|_| Mutex::new(SceneOutcome::NotStarted))
        .collect();
    let next = AtomicUsize::new(0);
    let one = |slot: usize| {
        let (index, id) = owned[slot];
        if layout.is_complete(id) {
            return SceneOutcome::Skipped;
        }
        if failed.load(Ordering::SeqCst) {
            return SceneOutcome::NotStarted;
        }
        let lock = match layout.lock_scene(id) {
            Ok(Some(lock)) => lock,
            Ok(None) => return SceneOutcome::Busy,
            Err(e) => {
                failed.store(true, Ordering::SeqCst);
                let mut slot = first_error.lock().expect("no panics while held");
                if slot.as_ref().is_none_or(|(i, _)| index < *i) {
                    *slot = Some((index, e));
                }
                return SceneOutcome::NotStarted;
            }
        };
        // The process that held the lock before us may have completed the scene.
        if layout.is_complete(id) {
            return SceneOutcome::Skipped;
        }
        let result = layout.begin_scene(id).and_then(|dir| {
            make(index, id, &dir).map_err(|message| DatasetError::Scene {
                scene: id.clone(),
                message,
            })?;
            layout.commit_scene(id)
        });
        let outcome = match result {
            Ok(_) => SceneOutcome::Generated,
            Err(e) => {
                layout.abandon_scene(id);
                failed.store(true, Ordering::SeqCst);
                let mut slot = first_error.lock().expect("no panics while held");
                if slot.as_ref().is_none_or(|(i, _)| index < *i) {
                    *slot = Some((index, e));
                }
                SceneOutcome::NotStarted
            }
        };
        drop(lock);
        outcome
    };
    std::thread::scope(|s| {
        for _ in 0..workers.clamp(1, owned.len().max(1)) {
            s.spawn(|| loop {
                let slot = next.fetch_add(1, Ordering::SeqCst);
                if slot >= owned.len() {
                    break;
                }
                let o = one(slot);
                *outcomes[slot].lock().expect("no panics while held") = o;
            });
        }
    });
    if let Some((_, e)) = first_error.into_inner().expect("no panics while held") {
        return Err(e);
    }
    Ok(RunReport {
        scenes: owned
            .iter()
            .zip(outcomes)
            .map(|((_, id), o)| {
                (
                    id.to_string(),
                    o.into_inner().expect("no panics while held"),
                )
            })
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("s{i:03}")).collect()
    }

    #[test]
    fn rerun_skips_complete_scenes_and_redoes_partial_ones() {
        let d = tempfile::tempdir().unwrap();
        let l = DatasetLayout::new(d.path());
        let calls = AtomicUsize::new(0);
        let make = |i: u64, _id: &str, dir: &Path| {
            calls.fetch_add(1, Ordering::SeqCst);
            std::fs::write(dir.join("x.txt"), i.to_string()).map_err(|e| e.to_string())
        };
        let r = run_scenes(&l, &ids(4), Shard::ALL, 2, make).unwrap();
        assert_eq!(r.count(SceneOutcome::Generated), 4);
        // Simulate a crash mid-scene: a partial folder and a missing scene.
        std::fs::remove_dir_all(l.scene_dir("s002")).unwrap();
        let p = l.begin_scene("s002").unwrap();
        std::fs::write(p.join("junk"), "half").unwrap();
        let r = run_scenes(&l, &ids(4), Shard::ALL, 2, make).unwrap();
        assert_eq!(r.count(SceneOutcome::Skipped), 3);
        assert_eq!(r.count(SceneOutcome::Generated), 1);
        assert_eq!(calls.load(Ordering::SeqCst), 5);
        assert!(!l.scene_dir("s002").join("junk").exists());
        assert_eq!(
            std::fs::read_to_string(l.scene_dir("s002").join("x.txt")).unwrap(),
            "2"
        );
    }

    #[test]
    fn a_scene_another_process_is_generating_is_left_alone() {
        let d = tempfile::tempdir().unwrap();
        let l = DatasetLayout::new(d.path());
        l.prepare().unwrap();
        // Another run holds s001 and has written half of it.
        let held = l.lock_scene("s001").unwrap().expect("free");
        let p = l.begin_scene("s001").unwrap();
        std::fs::write(p.join("half.txt"), "in progress").unwrap();
        let make = |_: u64, _: &str, _: &Path| Ok(());
        let r = run_scenes(&l, &ids(3), Shard::ALL, 2, make).unwrap();
        assert_eq!(r.scenes[1], ("s001".to_string(), SceneOutcome::Busy));
        assert_eq!(r.count(SceneOutcome::Generated), 2);
        assert!(
            p.join("half.txt").exists(),
            "the other run's work was removed"
        );
        // Once that run is gone (its lock released), a re-run takes the scene over.
        drop(held);
        let r = run_scenes(&l, &ids(3), Shard::ALL, 2, make).unwrap();
        assert_eq!(r.count(SceneOutcome::Generated), 1);
        assert!(l.is_complete("s001") && !p.exists());
    }

    #[test]
    fn shards_together_make_every_scene_once() {
        let d = tempfile::tempdir().unwrap();
        let l = DatasetLayout::new(d.path());
        let make = |_: u64, _: &str, _: &Path| Ok(());
        let a = run_scenes(&l, &ids(5), "0/2".parse().unwrap(), 2, make).unwrap();
        let b = run_scenes(&l, &ids(5), "1/2".parse().unwrap(), 2, make).unwrap();
        assert_eq!(a.scenes.len() + b.scenes.len(), 5);
        assert!(ids(5).iter().all(|id| l.is_complete(id)));
    }

    #[test]
    fn a_failing_scene_is_reported_and_completed_scenes_stay() {
        let d = tempfile::tempdir().unwrap();
        let l = DatasetLayout::new(d.path());
        let e = run_scenes(&l, &ids(4), Shard::ALL, 1, |i, _, _| {
            if i == 1 {
                Err("No space left on device (os error 28)".into())
            } else {
                Ok(())
            }
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("s001") && e.contains("No space left"), "{e}");
        assert!(l.is_complete("s000"));
        assert!(!l.scene_dir("s001").exists());
    }
}
