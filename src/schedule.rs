//! The order in which a benchmark's workers take its cells.
//!
//! The cells of one (scene, seed) pair share a set-up, made by the first of them, and pairs
//! whose scenes settle into the same world share a settled bed
//! ([`SetupCache`](crate::policy_bench::SetupCache)). Handed out in a fixed order, a worker
//! may take a cell whose set-up another worker is still making (it waits for it while its core
//! idles), or start a pair whose bed another worker is settling (it settles the same bed
//! again). [`CellQueue::next`] looks at what is being made when a worker asks and hands out,
//! in this order:
//!
//! 1. a cell whose pair's set-up is made: it runs at once, and draining made set-ups first
//!    keeps about one set-up per worker alive, however many pairs the benchmark has;
//! 2. the first cell of a pair not started (or whose started cells all ended without making
//!    its set-up: read back, or failed) whose bed is settled or not being settled; pairs with
//!    more cells first, as they hold more of the work;
//! 3. the first cell of such a pair whose bed another set-up is settling (it settles its own);
//! 4. a cell of a pair whose set-up is being made (it waits for it);
//!
//! each class in the benchmark's cell order. The order changes no run: a set-up made by
//! another cell, and a bed settled for another pair, are bit for bit the ones a cell makes
//! alone.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Mutex, MutexGuard, PoisonError};

/// What a [`CellQueue`] asks of the set-ups while it picks: answered without waiting.
pub trait SetupProgress<P> {
    /// Whether the set-up of `pair` is made (its other cells start from it at once).
    fn setup_made(&self, pair: &P) -> bool;
    /// Whether the shared bed `bed` (a [`BedShare`](crate::policy_bench::BedShare) key) is
    /// settled.
    fn bed_settled(&self, bed: &str) -> bool;
}

/// One cell as the queue sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QueuedCell<P> {
    /// The (scene, seed) pair whose set-up the cell shares.
    pub pair: P,
    /// The settled bed the pair shares with other pairs (`None`: it settles its own).
    pub bed: Option<String>,
}

/// The cells of one pair.
#[derive(Debug)]
struct Pair<P> {
    key: P,
    bed: Option<String>,
    /// Its cells' indices, in the benchmark's order.
    cells: Vec<usize>,
}

#[derive(Debug, Default)]
struct State {
    /// Per pair (by rank): how many of its cells have been handed out.
    handed: Vec<usize>,
    /// Per pair: how many handed cells have not ended.
    running: Vec<usize>,
    /// Pairs with at least one cell handed out and one left.
    open: BTreeSet<usize>,
    /// Pairs none of whose cells has been handed out, by rank.
    fresh: BTreeSet<usize>,
}

/// Hands a benchmark's cells to its workers, each once (see the module's documentation).
#[derive(Debug)]
pub struct CellQueue<P> {
    /// Pairs by rank: more cells first, then by their first cell.
    pairs: Vec<Pair<P>>,
    state: Mutex<State>,
}

/// A cell handed out; the queue counts it as running until the ticket is dropped.
#[derive(Debug)]
pub struct Ticket<'q, P> {
    queue: &'q CellQueue<P>,
    pair: usize,
    index: usize,
}

impl<P> Ticket<'_, P> {
    /// The cell's index in the list the queue was made from.
    pub fn index(&self) -> usize {
        self.index
    }
}

impl<P> Drop for Ticket<'_, P> {
    fn drop(&mut self) {
        let mut state = self.queue.lock();
        if let Some(r) = state.running.get_mut(self.pair) {
            *r = r.saturating_sub(1);
        }
    }
}

impl<P: Ord + Clone> CellQueue<P> {
    /// A queue of `cells`, in the benchmark's order. The cells of one pair must name the same
    /// bed (the first one's is used).
    pub fn new(cells: &[QueuedCell<P>]) -> Self {
        let mut by_key: BTreeMap<&P, usize> = BTreeMap::new();
        let mut pairs: Vec<Pair<P>> = Vec::new();
        for (i, c) in cells.iter().enumerate() {
            match by_key.get(&c.pair) {
                Some(&p) => pairs[p].cells.push(i),
                None => {
                    by_key.insert(&c.pair, pairs.len());
                    pairs.push(Pair {
                        key: c.pair.clone(),
                        bed: c.bed.clone(),
                        cells: vec![i],
                    });
                }
            }
        }
        // A stable sort: pairs of equal size keep the order of their first cells.
        pairs.sort_by_key(|p| std::cmp::Reverse(p.cells.len()));
        let n = pairs.len();
        CellQueue {
            pairs,
            state: Mutex::new(State {
                handed: vec![0; n],
                running: vec![0; n],
                open: BTreeSet::new(),
                fresh: (0..n).collect(),
            }),
        }
    }

    /// The next cell to run, or `None` once every cell has been handed out.
    pub fn next(&self, progress: &dyn SetupProgress<P>) -> Option<Ticket<'_, P>> {
        let mut state = self.lock();
        let pair = self.pick(&state, progress)?;
        let handed = state.handed[pair];
        let index = self.pairs[pair].cells[handed];
        state.handed[pair] += 1;
        state.running[pair] += 1;
        state.fresh.remove(&pair);
        if state.handed[pair] < self.pairs[pair].cells.len() {
            state.open.insert(pair);
        } else {
            state.open.remove(&pair);
        }
        Some(Ticket {
            queue: self,
            pair,
            index,
        })
    }

    fn pick(&self, state: &State, progress: &dyn SetupProgress<P>) -> Option<usize> {
        // The next cell index of a pair that has cells left.
        let next_cell = |p: usize| self.pairs[p].cells[state.handed[p]];
        let mut made = Vec::new();
        let mut making = Vec::new();
        // Started pairs whose set-up nobody is making: they count as not started.
        let mut stale = Vec::new();
        for &p in &state.open {
            if progress.setup_made(&self.pairs[p].key) {
                made.push(p);
            } else if state.running[p] > 0 {
                making.push(p);
            } else {
                stale.push(p);
            }
        }
        if let Some(p) = made.into_iter().min_by_key(|&p| next_cell(p)) {
            return Some(p);
        }
        // The beds being settled: those of the pairs whose set-up is being made, unsettled (a
        // pair whose set-up is made settles nothing, whatever its bed's slot holds).
        let settling: BTreeSet<&str> = (0..self.pairs.len())
            .filter(|&p| state.running[p] > 0 && !progress.setup_made(&self.pairs[p].key))
            .filter_map(|p| self.pairs[p].bed.as_deref())
            .filter(|bed| !progress.bed_settled(bed))
            .collect();
        let busy = |p: usize| {
            self.pairs[p]
                .bed
                .as_deref()
                .is_some_and(|bed| settling.contains(bed))
        };
        let mut unstarted: Vec<usize> = stale;
        unstarted.extend(state.fresh.iter().copied());
        unstarted.sort_unstable();
        if let Some(&p) = unstarted.iter().find(|&&p| !busy(p)) {
            return Some(p);
        }
        if let Some(&p) = unstarted.first() {
            return Some(p);
        }
        making.into_iter().min_by_key(|&p| next_cell(p))
    }
}

impl<P> CellQueue<P> {
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;

    /// Set-ups and beds marked made by hand.
    #[derive(Default)]
    struct Progress {
        made: RefCell<BTreeSet<&'static str>>,
        settled: RefCell<BTreeSet<&'static str>>,
    }

    impl SetupProgress<&'static str> for Progress {
        fn setup_made(&self, pair: &&'static str) -> bool {
            self.made.borrow().contains(pair)
        }
        fn bed_settled(&self, bed: &str) -> bool {
            self.settled.borrow().contains(bed)
        }
    }

    fn cell(pair: &'static str, bed: Option<&str>) -> QueuedCell<&'static str> {
        QueuedCell {
            pair,
            bed: bed.map(str::to_string),
        }
    }

    /// The paper suite's shape for one seed: three letters of three cells on one bed, then
    /// two single-cell scenes on beds of their own.
    fn suite() -> Vec<QueuedCell<&'static str>> {
        let mut cells = Vec::new();
        for letter in ["C", "E", "S"] {
            for _ in 0..3 {
                cells.push(cell(letter, Some("flat")));
            }
        }
        cells.push(cell("tap", None));
        cells.push(cell("pt", None));
        cells
    }

    #[test]
    fn no_worker_waits_on_a_set_up_or_settles_a_bed_twice_while_other_work_is_free() {
        let cells = suite();
        let queue = CellQueue::new(&cells);
        let progress = Progress::default();
        let c = queue.next(&progress).expect("a cell");
        assert_eq!(c.index(), 0, "the biggest pair first");
        // The C is settling the letters' bed: the second worker takes a scene of another bed,
        // not another C (it would wait) nor the E (it would settle the bed again).
        let tap = queue.next(&progress).expect("a cell");
        assert_eq!(cells[tap.index()].pair, "tap");
        drop(tap);
        // The bed settled, the C's scripted target still being made: the E starts on the bed.
        progress.settled.borrow_mut().insert("flat");
        let e = queue.next(&progress).expect("a cell");
        assert_eq!(cells[e.index()].pair, "E");
        // The C's set-up made: its other cells come before any new set-up.
        progress.made.borrow_mut().insert("C");
        let c2 = queue.next(&progress).expect("a cell");
        let c3 = queue.next(&progress).expect("a cell");
        assert_eq!((c2.index(), c3.index()), (1, 2));
        // The E's still being made: the Σ, on the settled bed, starts next.
        let s = queue.next(&progress).expect("a cell");
        assert_eq!(cells[s.index()].pair, "S");
        let pt = queue.next(&progress).expect("a cell");
        assert_eq!(cells[pt.index()].pair, "pt");
        // Only cells of pairs being made are left: they are still handed out (and wait).
        let waits = queue.next(&progress).expect("a cell");
        assert_eq!(cells[waits.index()].pair, "E");
        let mut rest = vec![waits.index()];
        while let Some(t) = queue.next(&progress) {
            rest.push(t.index());
        }
        assert_eq!(
            rest,
            vec![4, 5, 7, 8],
            "every cell once, in order within a class"
        );
        drop((c, e, c2, c3, s, pt));
    }

    #[test]
    fn a_pair_whose_bed_is_being_settled_starts_when_nothing_else_is_left() {
        let cells = vec![cell("C", Some("flat")), cell("E", Some("flat"))];
        let queue = CellQueue::new(&cells);
        let progress = Progress::default();
        let c = queue.next(&progress).expect("a cell");
        let e = queue
            .next(&progress)
            .expect("it settles its own rather than idle");
        assert_eq!((c.index(), e.index()), (0, 1));
        assert!(queue.next(&progress).is_none());
    }

    #[test]
    fn a_bed_counts_as_being_settled_only_while_a_set_up_on_it_is_being_made() {
        // The C made its set-up on a bed of its own (the shared slot stays empty): nobody is
        // settling the letters' bed, so the E (ranked before the tap) starts and settles it.
        let cells = vec![
            cell("C", Some("flat")),
            cell("E", Some("flat")),
            cell("tap", None),
        ];
        let queue = CellQueue::new(&cells);
        let progress = Progress::default();
        let c = queue.next(&progress).expect("a cell");
        assert_eq!(c.index(), 0);
        progress.made.borrow_mut().insert("C");
        let e = queue.next(&progress).expect("a cell");
        assert_eq!(e.index(), 1, "the bed is free");
        drop((c, e));
    }

    #[test]
    fn a_pair_whose_cells_ended_without_a_set_up_counts_as_not_started() {
        // A read-back (or failed) first cell makes no set-up: the pair's next cell is not
        // deferred as if someone were making it.
        let cells = vec![
            cell("C", None),
            cell("C", None),
            cell("tap", None),
            cell("pt", None),
        ];
        let queue = CellQueue::new(&cells);
        let progress = Progress::default();
        let first = queue.next(&progress).expect("a cell");
        assert_eq!(first.index(), 0);
        let tap = queue.next(&progress).expect("a cell");
        assert_eq!(tap.index(), 2, "the C's set-up is being made");
        drop(first);
        let again = queue.next(&progress).expect("a cell");
        assert_eq!(
            again.index(),
            1,
            "nobody makes the C's set-up now: it is free work"
        );
        drop(tap);
    }

    #[test]
    fn made_set_ups_are_drained_before_new_ones_start() {
        // Many pairs, one worker taking cell after cell: a made set-up's cells go first, so one
        // set-up is alive at a time (with W workers, about W).
        let pairs = ["a", "b", "c", "d", "e", "f"];
        let cells: Vec<_> = pairs
            .iter()
            .flat_map(|p| [cell(p, None), cell(p, None), cell(p, None)])
            .collect();
        let queue = CellQueue::new(&cells);
        let progress = Progress::default();
        let mut alive = BTreeSet::new();
        let mut most_alive = 0;
        let mut left: BTreeMap<&str, usize> = pairs.iter().map(|p| (*p, 3)).collect();
        while let Some(t) = queue.next(&progress) {
            let pair = cells[t.index()].pair;
            // The cell makes its pair's set-up (or takes it) and ends.
            progress.made.borrow_mut().insert(pair);
            alive.insert(pair);
            most_alive = most_alive.max(alive.len());
            let l = left.get_mut(pair).expect("a pair");
            *l -= 1;
            if *l == 0 {
                alive.remove(pair);
            }
        }
        assert!(left.values().all(|&l| l == 0));
        assert_eq!(most_alive, 1, "one worker at a time here: one set-up alive");
    }
}
