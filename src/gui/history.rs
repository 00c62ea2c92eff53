//! Undo and redo with one step per gesture: a change is recorded once the
//! state differs from the last recorded one while no gesture is in progress
//! (no pointer button or nudge key held), like egui's `Undoer` recording a
//! point once the state is stable.

/// Most undo steps kept.
pub const MAX_STEPS: usize = 200;

/// Undo/redo stacks over snapshots of `T`.
#[derive(Clone, Debug)]
pub struct History<T> {
    undo: Vec<T>,
    redo: Vec<T>,
    committed: T,
}

impl<T: Clone + PartialEq> History<T> {
    /// A history whose baseline is `state`.
    #[must_use]
    pub fn new(state: T) -> Self {
        Self {
            undo: Vec::new(),
            redo: Vec::new(),
            committed: state,
        }
    }

    /// Forgets every step; `state` becomes the baseline (after loading a new scene).
    pub fn reset(&mut self, state: T) {
        self.undo.clear();
        self.redo.clear();
        self.committed = state;
    }

    /// Replaces the baseline without recording a step (a change the program
    /// made, e.g. the light set from a new estimate).
    pub fn rebase(&mut self, state: T) {
        self.committed = state;
    }

    /// Called once per frame: records `current` as one step when it differs
    /// from the last recorded state and no gesture is in progress.
    pub fn observe(&mut self, current: &T, gesture_in_progress: bool) {
        if !gesture_in_progress && *current != self.committed {
            self.undo
                .push(std::mem::replace(&mut self.committed, current.clone()));
            if self.undo.len() > MAX_STEPS {
                self.undo.remove(0);
            }
            self.redo.clear();
        }
    }

    /// Steps back; `current` is replaced by the previous state. A change not
    /// yet recorded is recorded first, so it can be redone.
    pub fn undo(&mut self, current: &mut T) -> bool {
        self.observe(current, false);
        let Some(prev) = self.undo.pop() else {
            return false;
        };
        self.redo
            .push(std::mem::replace(&mut self.committed, prev.clone()));
        *current = prev;
        true
    }

    /// Steps forward again.
    pub fn redo(&mut self, current: &mut T) -> bool {
        if *current != self.committed {
            // A new change since the undo: it replaces the redo branch.
            self.observe(current, false);
            return false;
        }
        let Some(next) = self.redo.pop() else {
            return false;
        };
        self.undo
            .push(std::mem::replace(&mut self.committed, next.clone()));
        *current = next;
        true
    }

    /// Whether there is a step to undo (counting an unrecorded change).
    #[must_use]
    pub fn can_undo(&self, current: &T) -> bool {
        !self.undo.is_empty() || *current != self.committed
    }

    /// Whether there is a step to redo.
    #[must_use]
    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Number of recorded undo steps.
    #[must_use]
    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gesture_is_one_step() {
        let mut h = History::new(0);
        let mut s = 0;
        // A drag over five frames: intermediate values are not recorded.
        for v in 1..=5 {
            s = v;
            h.observe(&s, true);
        }
        h.observe(&s, false);
        assert_eq!(h.undo_len(), 1);
        assert!(h.undo(&mut s));
        assert_eq!(s, 0);
        assert!(h.redo(&mut s));
        assert_eq!(s, 5);
        assert!(!h.redo(&mut s));
    }

    #[test]
    fn new_change_clears_redo_and_unrecorded_change_can_be_undone() {
        let mut h = History::new(1);
        let mut s = 2;
        h.observe(&s, false);
        assert!(h.undo(&mut s));
        assert_eq!(s, 1);
        s = 7;
        h.observe(&s, false);
        assert!(!h.can_redo());
        // Unrecorded change (gesture still held): undo records and reverts it.
        s = 9;
        h.observe(&s, true);
        assert!(h.undo(&mut s));
        assert_eq!(s, 7);
        assert!(h.redo(&mut s));
        assert_eq!(s, 9);
        h.reset(3);
        assert!(!h.can_undo(&3));
    }

    #[test]
    fn history_is_bounded() {
        let mut h = History::new(0);
        for v in 1..=(MAX_STEPS as i32 + 50) {
            h.observe(&v, false);
        }
        assert_eq!(h.undo_len(), MAX_STEPS);
    }
}
