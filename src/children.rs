//! The one pool of child processes that `runout sweep` and `runout ensemble` run their
//! runs through: at most `jobs` at a time, each started when a slot frees, each reported
//! as it ends. A child started here is told its parent's pid (`RUNOUT_PARENT_PID`), and
//! a run that `watch_parent` watches stops, as on Ctrl-C, once that parent is gone, so a
//! killed driver leaves no runs writing into its folders.

use anyhow::{Context, Result};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// The environment variable a pool child reads its parent's pid from.
pub const PARENT_ENV: &str = "RUNOUT_PARENT_PID";

/// A child that has ended.
pub struct Ended {
    pub status: ExitStatus,
    pub wall_s: f64,
    /// The child, its pipes still to read.
    pub child: Child,
}

/// Runs `tasks` in order, `jobs` at a time. `start(k)` gives task k's command, set up
/// (arguments, pipes); the pool adds `RUNOUT_PARENT_PID` and spawns it. `ended(k, r)`
/// hears of each task as it ends: `Err` when it could not be started, which does not stop
/// the others. Once `stop()` holds, no task is started; the pool waits for the running
/// ones (which stop on the same signal) and returns true.
pub fn run(
    tasks: Vec<usize>,
    jobs: usize,
    mut start: impl FnMut(usize) -> Result<Command>,
    mut ended: impl FnMut(usize, Result<Ended>) -> Result<()>,
    stop: impl Fn() -> bool,
) -> Result<bool> {
    let mut pending: Vec<usize> = tasks.into_iter().rev().collect();
    let mut running: Vec<(usize, Child, Instant)> = Vec::new();
    let pid = std::process::id().to_string();
    loop {
        let stopping = stop();
        while !stopping && running.len() < jobs.max(1) {
            let Some(k) = pending.pop() else { break };
            match start(k).and_then(|mut c| c.env(PARENT_ENV, &pid).spawn().context("cannot start it")) {
                Ok(child) => running.push((k, child, Instant::now())),
                Err(e) => ended(k, Err(e))?,
            }
        }
        if running.is_empty() {
            return Ok(stopping);
        }
        std::thread::sleep(Duration::from_millis(50));
        let mut still = Vec::new();
        for (k, mut child, started) in running.drain(..) {
            match child.try_wait()? {
                None => still.push((k, child, started)),
                Some(status) => ended(k, Ok(Ended { status, wall_s: started.elapsed().as_secs_f64(), child }))?,
            }
        }
        running = still;
    }
}

/// In a child the pool started: calls `gone` once the parent that started it has gone
/// (a kill -9 of the driver reparents its children), from a thread that looks twice a
/// second. Nothing to do in a process the pool did not start, or whose parent is not the
/// one the pool named (a member under `mpirun`, whose parent is mpirun).
pub fn watch_parent(gone: impl Fn() + Send + 'static) {
    let Some(expected) = std::env::var(PARENT_ENV).ok().and_then(|p| p.parse::<u32>().ok()) else { return };
    if std::os::unix::process::parent_id() != expected {
        return;
    }
    std::thread::spawn(move || loop {
        std::thread::sleep(Duration::from_millis(500));
        if std::os::unix::process::parent_id() != expected {
            gone();
            return;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_most_jobs_run_at_once_and_every_task_ends_once() {
        let mut order = Vec::new();
        let stopped = run(
            (0..5).collect(),
            2,
            |k| {
                let mut c = Command::new("sh");
                c.args(["-c", &format!("test \"${PARENT_ENV}\" = {} && exit {}", std::process::id(), k % 2)]);
                Ok(c)
            },
            |k, r| {
                let e = r.unwrap();
                assert_eq!(e.status.code(), Some((k % 2) as i32), "task {k} saw its parent's pid");
                order.push(k);
                Ok(())
            },
            || false,
        )
        .unwrap();
        assert!(!stopped);
        order.sort();
        assert_eq!(order, vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn a_task_that_cannot_start_is_reported_and_the_rest_run() {
        let (mut failed, mut ran) = (Vec::new(), 0);
        run(
            (0..3).collect(),
            1,
            |k| Ok(Command::new(if k == 1 { "/nonexistent/runout" } else { "true" })),
            |k, r| {
                match r {
                    Ok(_) => ran += 1,
                    Err(_) => failed.push(k),
                }
                Ok(())
            },
            || false,
        )
        .unwrap();
        assert_eq!((failed, ran), (vec![1], 2));
    }

    #[test]
    fn once_stopped_nothing_more_starts() {
        let mut started = 0;
        let stopped = run(
            (0..4).collect(),
            2,
            |_| {
                started += 1;
                Ok(Command::new("true"))
            },
            |_, _| Ok(()),
            || true,
        )
        .unwrap();
        assert!(stopped);
        assert_eq!(started, 0);
    }
}
