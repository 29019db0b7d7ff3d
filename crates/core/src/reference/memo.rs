//! A process-wide memo of Cartesian paths' joint references.
//!
//! A Cartesian task's joint reference (`cartesian_waypoints`: an IK solved or
//! integrated at every control sample) is a pure function of the nominal
//! model, the frame, the start posture, the waypoints, the speed, the control
//! period, the hold and the IK. A benchmark suite runs each path once per
//! controller and subject (the default suite: 46 trials per path per worker),
//! and before this memo each trial solved it again: 12 % of a Cartesian
//! trial's time went to the IK's singular values alone, about 270 ms of a
//! 15 s ETS-MARSE path at 2 kHz (issue 19, `exorehab perf suite`).
//!
//! The key is the model (compared with `==`, so a perturbed or reloaded model
//! never gets another model's reference) and the exact bits of every other
//! argument. Errors are not kept: a refused path is refused again. At most
//! [`MEMO_ENTRIES`] references of at most [`MEMO_BYTES`] in all are kept,
//! the least recently used dropped first. A hit returns a copy of the same
//! `Task`, so results are bit-identical with and without the memo
//! (`crates/core/tests/memo.rs`).

use std::sync::{Mutex, OnceLock};

use crate::error::Result;
use crate::multibody::model::{FrameId, Model};
use crate::reference::trajectory::{cartesian_waypoints, CartesianIk, Task};

/// References kept at most (a suite's Cartesian paths per robot, with room).
pub const MEMO_ENTRIES: usize = 16;
/// Bytes of references kept at most (a 15 s path at 2 kHz on 7 joints is 7.4 MB).
pub const MEMO_BYTES: usize = 256 << 20;

#[derive(PartialEq)]
struct Key {
    model: Model,
    frame: FrameId,
    /// Every float argument by its bits: q0, waypoints, speed, dt, hold, swivel.
    bits: Vec<u64>,
    method: u8,
}

struct Entry {
    key: Key,
    task: Task,
    bytes: usize,
    used: u64,
}

#[derive(Default)]
struct Memo {
    entries: Vec<Entry>,
    clock: u64,
    hits: u64,
    misses: u64,
}

fn memo() -> &'static Mutex<Memo> {
    static MEMO: OnceLock<Mutex<Memo>> = OnceLock::new();
    MEMO.get_or_init(|| Mutex::new(Memo::default()))
}

fn task_bytes(task: &Task) -> usize {
    match task {
        Task::Sampled { q, qd, qdd, x, .. } => 8 * (q.len() + qd.len() + qdd.len()) + 72 * x.len(),
        _ => 0,
    }
}

/// [`cartesian_waypoints`], memoised (see the module docs).
#[allow(clippy::too_many_arguments)]
pub fn cartesian_waypoints_memo(
    model: &Model,
    frame: FrameId,
    q0: &[f64],
    waypoints: &[[f64; 3]],
    speed: f64,
    dt: f64,
    hold: f64,
    method: CartesianIk,
) -> Result<Task> {
    let (tag, swivel) = match method {
        CartesianIk::Dls => (0, 0.0),
        CartesianIk::PseudoInverse => (1, 0.0),
        CartesianIk::HumanLike { swivel } => (2, swivel),
        CartesianIk::PointToPoint => (3, 0.0),
    };
    let bits = q0
        .iter()
        .chain(waypoints.iter().flatten())
        .chain([speed, dt, hold, swivel].iter())
        .map(|v| v.to_bits())
        .collect();
    let key = Key { model: model.clone(), frame, bits, method: tag };
    {
        // A poisoned lock (a panic elsewhere while holding it) only loses the memo.
        let mut m = memo().lock().unwrap_or_else(|p| p.into_inner());
        m.clock += 1;
        let now = m.clock;
        if let Some(i) = m.entries.iter().position(|e| e.key == key) {
            m.hits += 1;
            m.entries[i].used = now;
            return Ok(m.entries[i].task.clone());
        }
        m.misses += 1;
    }
    // Solved outside the lock: another thread's path does not wait for this one.
    let task = cartesian_waypoints(model, frame, q0, waypoints, speed, dt, hold, method)?;
    let bytes = task_bytes(&task);
    if bytes <= MEMO_BYTES {
        let mut m = memo().lock().unwrap_or_else(|p| p.into_inner());
        if !m.entries.iter().any(|e| e.key == key) {
            while !m.entries.is_empty()
                && (m.entries.len() >= MEMO_ENTRIES
                    || m.entries.iter().map(|e| e.bytes).sum::<usize>() + bytes > MEMO_BYTES)
            {
                let oldest = (0..m.entries.len()).min_by_key(|&i| m.entries[i].used).unwrap_or(0);
                m.entries.swap_remove(oldest);
            }
            let used = m.clock;
            m.entries.push(Entry { key, task: task.clone(), bytes, used });
        }
    }
    Ok(task)
}

/// (hits, misses, references kept) since the process started.
pub fn memo_stats() -> (u64, u64, usize) {
    let m = memo().lock().unwrap_or_else(|p| p.into_inner());
    (m.hits, m.misses, m.entries.len())
}
