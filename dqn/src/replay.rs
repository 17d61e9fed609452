//! Experience replay: a ring of the last `capacity` transitions of one seed. A transition is
//! stored by state indices of the training MDP, not by observations: an observation is a pure
//! function of the state (see `obs`), so this is exact and 16 bytes a transition.

use rand::RngExt;

use crate::Rng;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub s: u32,
    /// The action (0..4, North South East West), not the row.
    pub action: u8,
    pub reward: f32,
    pub next: u32,
    /// The episode ended in a terminal state (a cut by the step cap is not terminal: the
    /// target still bootstraps on the next state).
    pub terminal: bool,
}

#[derive(Debug, Clone)]
pub struct Replay {
    capacity: usize,
    items: Vec<Transition>,
    /// Where the next transition goes once the ring is full.
    head: usize,
}

impl Replay {
    pub fn new(capacity: usize) -> Replay {
        Replay {
            capacity,
            items: Vec::with_capacity(capacity.min(1 << 16)),
            head: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Bytes the memory holds once full: its allocation grows to exactly this (see `push`).
    pub fn bytes_at_capacity(&self) -> usize {
        self.capacity * std::mem::size_of::<Transition>()
    }

    /// Bytes allocated now.
    pub fn allocated_bytes(&self) -> usize {
        crate::allocated(&self.items)
    }

    pub fn push(&mut self, t: Transition) {
        if self.items.len() < self.capacity {
            // Grow by doubling, but never past the capacity: a Vec's own doubling would
            // take 100,000 transitions to an allocation of 131,072.
            let len = self.items.len();
            if len == self.items.capacity() {
                self.items
                    .reserve_exact(len.max(1).min(self.capacity - len));
            }
            self.items.push(t);
        } else {
            self.items[self.head] = t;
            self.head = (self.head + 1) % self.capacity;
        }
    }

    /// `n` transitions drawn uniformly, with replacement (as PacmanDQN's `random.sample` is
    /// close to for a 10^5 memory and a batch of 32).
    pub fn sample<'a>(
        &'a self,
        n: usize,
        rng: &'a mut Rng,
    ) -> impl Iterator<Item = &'a Transition> {
        (0..n).map(move |_| &self.items[rng.random_range(0..self.items.len())])
    }
}
