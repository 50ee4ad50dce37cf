//! Screening of the multi-start: each start reports its objective once,
//! when its KKT residual first reaches [`SCREEN_TOLERANCE`] (or at its end,
//! if it gets there first), and stops there if that objective is more
//! than [`SCREEN_MARGIN`] above another start's. Why: a start heading for
//! a clearly worse basin (the upper basin of a gravity-gradient 180° roll,
//! 83 % above the lower one) spends most of its iterations converging an
//! optimum that cannot be kept.
//!
//! The decision is the one every start's report (or end) gives, so it
//! depends on the starts' values, never on the threads' timing: the
//! outcome is deterministic. Meanwhile a start at its checkpoint goes on
//! past it while no start waits for a slot (told to stop, it goes back to
//! its checkpoint); once one does, it gives up its thread's slot (and its
//! SQP clock stops), and slots go to the lowest-numbered start waiting for
//! one; a start not yet at its checkpoint is running or next in line for
//! a slot, so every start is eventually decided.
//!
//! A start whose objective is close enough to the least any start can
//! report (the objective's floor, [`crate::ocp::objective_floor`]) goes
//! on at once: no report can put it outside the margin, so waiting could
//! not change its decision.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};

use zpm_solver::Checkpoint;

/// The scaled KKT residual at which a start reports its objective: on
/// the shipped files the objective there is at most 3.9 % above the same
/// start's converged one (never below), and a start far from the best
/// basin reaches it in a fraction of its iterations.
pub const SCREEN_TOLERANCE: f64 = 1e-3;

/// A start whose objective at [`SCREEN_TOLERANCE`] exceeds the lowest
/// start's by more than this share of its magnitude stops there: five
/// times the largest gap measured on the shipped files between a start's
/// objective there and at convergence (3.9 %, euler_axis120_gg), so only
/// a basin clearly worse than the best is left unconverged (the shipped
/// files' worse basins are 17 % to 280 % above their best; one within
/// the margin is converged and compared at full tolerance).
pub const SCREEN_MARGIN: f64 = 0.2;

/// What a start reported.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Report {
    /// Not yet.
    Pending,
    /// Its objective (the problem's units), at the screening tolerance or
    /// at its converged end.
    Objective(f64),
    /// It ended without converging: nothing to compare with.
    Nothing,
}

/// The shared state of one multi-start's screening.
pub struct Screen {
    state: Mutex<State>,
    changed: Condvar,
    slots: usize,
    /// The least objective any start can report (0 when none is known).
    floor: f64,
}

struct State {
    reports: Vec<Report>,
    /// Slots in use.
    running: usize,
    /// Starts waiting for a slot.
    queued: Vec<usize>,
}

impl Screen {
    /// The screening of `starts` starts run on `slots` threads at a time.
    pub fn new(starts: usize, slots: usize) -> Arc<Self> {
        Self::above(starts, slots, 0.0)
    }

    /// [`Screen::new`] for starts whose objectives are at least `floor`
    /// (the reports' units; 0 when none is known).
    pub fn above(starts: usize, slots: usize, floor: f64) -> Arc<Self> {
        Arc::new(Self {
            state: Mutex::new(State {
                reports: vec![Report::Pending; starts],
                running: 0,
                queued: Vec::new(),
            }),
            changed: Condvar::new(),
            slots: slots.max(1),
            floor: if floor.is_finite() { floor } else { 0.0 },
        })
    }

    /// The state; a thread that panicked holding the lock left it
    /// consistent (no update can panic part-way), so it is taken as is.
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Wait for a slot: the lowest-numbered start waiting gets the next.
    pub fn acquire(&self, i: usize) {
        let mut st = self.lock();
        st.queued.push(i);
        loop {
            let first = st.queued.iter().copied().min() == Some(i);
            if first && st.running < self.slots {
                break;
            }
            st = self
                .changed
                .wait(st)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        }
        st.queued.retain(|&q| q != i);
        st.running += 1;
        self.changed.notify_all();
    }

    /// Give a slot back (each [`Screen::acquire`] is matched by one).
    pub fn release(&self) {
        let mut st = self.lock();
        debug_assert!(st.running > 0, "a slot released twice");
        st.running = st.running.saturating_sub(1);
        self.changed.notify_all();
    }

    /// Hold a slot for work beside the starts (no start of its own, no
    /// report), until the returned guard drops: the starts then run on one
    /// slot fewer, so the threads stay within the cores.
    pub fn reserve(self: &Arc<Self>) -> Reserved {
        self.lock().running += 1;
        Reserved(Arc::clone(self))
    }

    /// Start `i`'s report, once: later ones are ignored (a start that
    /// reported at the screening tolerance keeps that report).
    pub fn report(&self, i: usize, objective: Option<f64>) {
        let mut st = self.lock();
        if let Some(r) = st.reports.get_mut(i)
            && *r == Report::Pending
        {
            *r = objective
                .filter(|f| f.is_finite())
                .map_or(Report::Nothing, Report::Objective);
            // Only a new report wakes the waiting starts: a start going on
            // past its checkpoint repeats its report at every iteration.
            self.changed.notify_all();
        }
    }

    /// Whether a start that reported `objective` goes on: wait until every
    /// start has reported, then compare with the lowest objective.
    fn goes_on(&self, objective: f64) -> bool {
        let mut st = self.lock();
        while st.reports.contains(&Report::Pending) {
            st = self
                .changed
                .wait(st)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        }
        within_margin(objective, lowest(&st.reports))
    }

    /// The decision for start `i`, which reported `objective`: made once
    /// every start has reported, or at once where no report could change
    /// it ([`surely_within`]). Before that, `None` while the start may go
    /// on past its checkpoint (not `wait`, and no start waits for a slot);
    /// otherwise it gives its slot back, waits for the decision and takes a
    /// slot again. Why go on: a start that would wait leaves its core idle
    /// while the last starts get to their reports; going on uses it, and a
    /// start told to stop returns to its checkpoint, so the outcome is the
    /// same.
    fn decide(&self, i: usize, objective: f64, wait: bool) -> Option<bool> {
        self.report(i, Some(objective));
        if surely_within(objective, self.floor) {
            return Some(true);
        }
        {
            let st = self.lock();
            if !st.reports.contains(&Report::Pending) {
                return Some(within_margin(objective, lowest(&st.reports)));
            }
            if !wait && st.queued.is_empty() {
                return None;
            }
        }
        self.release();
        let go = self.goes_on(objective);
        self.acquire(i);
        Some(go)
    }

    /// The checkpoint of start `i` ([`Screen::decide`]).
    pub fn checkpoint(self: &Arc<Self>, i: usize) -> Checkpoint {
        let screen = Arc::clone(self);
        Checkpoint {
            tolerance: SCREEN_TOLERANCE,
            decide: Arc::new(move |objective, wait| screen.decide(i, objective, wait)),
        }
    }
}

/// The lowest objective reported (infinite when none is).
fn lowest(reports: &[Report]) -> f64 {
    reports
        .iter()
        .filter_map(|r| match *r {
            Report::Objective(f) => Some(f),
            _ => None,
        })
        .fold(f64::INFINITY, f64::min)
}

/// Whether `objective` is within [`SCREEN_MARGIN`] of `lowest` (always
/// when there is no lowest).
fn within_margin(objective: f64, lowest: f64) -> bool {
    !lowest.is_finite() || objective <= lowest + SCREEN_MARGIN * lowest.abs()
}

/// Whether `objective` is within [`SCREEN_MARGIN`] of any report when
/// every report is at least `floor` (positive): at most half the margin
/// above it, so a report may even fall below the floor by about 8 % (a
/// checkpoint's iterate need not hold the peak's bound exactly) and the
/// decision is still the same.
fn surely_within(objective: f64, floor: f64) -> bool {
    floor > 0.0 && objective <= (1.0 + SCREEN_MARGIN / 2.0) * floor
}

/// A start's hold on its slot and its report: on drop (the solve ended,
/// or panicked) it reports nothing if the start had not reported, and
/// gives the slot back.
pub struct Hold {
    screen: Arc<Screen>,
    i: usize,
}

impl Hold {
    /// Take a slot for start `i`.
    pub fn take(screen: &Arc<Screen>, i: usize) -> Self {
        screen.acquire(i);
        Self {
            screen: Arc::clone(screen),
            i,
        }
    }
}

impl Drop for Hold {
    fn drop(&mut self) {
        self.screen.report(self.i, None);
        self.screen.release();
    }
}

/// A slot held by [`Screen::reserve`], given back on drop.
pub struct Reserved(Arc<Screen>);

impl Drop for Reserved {
    fn drop(&mut self) {
        self.0.release();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_margin_is_relative_to_the_lowest() {
        let (inside, outside) = (1.0 + 0.9 * SCREEN_MARGIN, 1.0 + 1.1 * SCREEN_MARGIN);
        assert!(within_margin(inside, 1.0));
        assert!(!within_margin(outside, 1.0));
        assert!(within_margin(0.5, 1.0));
        assert!(within_margin(7.0, f64::INFINITY));
        // A negative lowest objective: the margin is on its magnitude.
        assert!(within_margin(inside - 2.0, -1.0));
        assert!(!within_margin(outside - 2.0, -1.0));
    }

    #[test]
    fn a_start_near_the_floor_goes_on_without_waiting() {
        let floor = 10.0;
        let screen = Screen::above(3, 1, floor);
        let _h0 = Hold::take(&screen, 0);
        // Two starts have not reported, and a third would wait for the
        // slot: near the floor the decision is made at once ...
        let edge = (1.0 + SCREEN_MARGIN / 2.0) * floor;
        assert_eq!(screen.decide(0, edge, true), Some(true));
        // ... and it is the one the reports would give, down to 8 % below
        // the floor.
        assert!(within_margin(edge, 0.917 * floor));
        assert!(surely_within((1.0 + SCREEN_MARGIN / 2.0) * floor, floor));
        assert!(!surely_within((1.0 + 0.6 * SCREEN_MARGIN) * floor, floor));
        assert!(!surely_within(1.0, 0.0));
    }

    #[test]
    fn a_start_is_compared_with_the_lowest_report() {
        let (inside, outside) = (
            10.0 * (1.0 + 0.9 * SCREEN_MARGIN),
            10.0 * (1.0 + 1.1 * SCREEN_MARGIN),
        );
        let screen = Screen::new(3, 2);
        screen.report(0, Some(outside));
        screen.report(1, None);
        screen.report(2, Some(10.0));
        // Start 1 reported nothing; start 2 is the lowest.
        assert!(screen.goes_on(10.0));
        assert!(screen.goes_on(inside));
        assert!(!screen.goes_on(outside));
    }

    #[test]
    fn a_start_goes_on_past_its_checkpoint_while_no_start_waits_for_a_slot() {
        let screen = Screen::new(2, 2);
        let _h0 = Hold::take(&screen, 0);
        let _h1 = Hold::take(&screen, 1);
        // Start 1 runs and has not reported; no start waits for a slot.
        assert_eq!(screen.decide(0, 1.0, false), None);
        // Its report makes the decision, for both.
        let outside = 1.0 + 1.5 * SCREEN_MARGIN;
        assert_eq!(screen.decide(1, outside, false), Some(false));
        assert_eq!(screen.decide(0, 1.0, false), Some(true));
    }

    #[test]
    fn a_start_waits_at_its_checkpoint_when_another_needs_its_slot() {
        let screen = Screen::new(3, 2);
        let h0 = Hold::take(&screen, 0);
        let h1 = Hold::take(&screen, 1);
        screen.report(1, Some(1.0));
        std::thread::scope(|s| {
            let queued = s.spawn(|| {
                let _hold = Hold::take(&screen, 2);
                screen.decide(2, 3.0, true)
            });
            while screen.lock().queued.is_empty() {
                std::thread::yield_now();
            }
            // Start 2 waits for a slot: start 0 gives its own and waits for
            // the decision, which start 2's report completes.
            assert_eq!(screen.decide(0, 1.1, false), Some(true));
            drop(h1);
            assert_eq!(queued.join().expect("no panic"), Some(false));
        });
        drop(h0);
    }

    #[test]
    fn threads_decide_the_same_whatever_their_order() {
        // Four starts on two slots, each reporting from its own thread,
        // spawned last first: start 0 is far above start 3 and stops, as
        // does start 2; start 1 is within the margin.
        let objectives = [1.5, 1.0 + SCREEN_MARGIN / 2.0, 2.0, 0.99];
        let screen = Screen::new(4, 2);
        let decisions: Vec<bool> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..4)
                .rev()
                .map(|i| {
                    let screen = Arc::clone(&screen);
                    scope.spawn(move || {
                        let _hold = Hold::take(&screen, i);
                        (screen.checkpoint(i).decide)(objectives[i], true).expect("waited for")
                    })
                })
                .collect();
            let mut d: Vec<bool> = handles.into_iter().map(|h| h.join().unwrap()).collect();
            d.reverse();
            d
        });
        assert_eq!(decisions, vec![false, true, false, true]);
    }
}
