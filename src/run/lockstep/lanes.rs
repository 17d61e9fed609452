//! The lockstep engine proper: `L` runs at once, one step of every lane per iteration.
//!
//! A job's runs fill the lanes; a lane whose run finishes takes the next one, so lanes stay
//! busy however unevenly episodes end. Each lane has its own run's Q table, trace, streams
//! and state; what is shared is the loop. The streams of all lanes advance together (an
//! iteration draws two environment words and two agent words in every lane, four when a
//! lane plays the authors' SARSA) and a lane then keeps as many agent words as its
//! decisions used (0, 2 or 4): a lane's streams advance exactly as the scalar reference's,
//! whichever lane it is.
//!
//! Why the iteration is cut into phases, each a short loop over the lanes: a step is a
//! chain of dependent loads (the state's row, its successor slots, the successor's Q
//! slots), each a likely cache miss on the larger MDPs. One lane's chain cannot go faster
//! than its loads; the lanes' chains are independent, and a phase that issues the same
//! load for every lane back to back lets the CPU have all of them in flight at once (a
//! lane's whole step is too long a stretch of code for the CPU's window to overlap more
//! than two). The phases: step (the successor), learn (trace, Q-learning's update, the
//! successor's Q slots), decide (all lanes' choices at once, straight-line arithmetic that
//! is compiled for AVX2 where the CPU has it, chosen at run time by `pulp`),
//! take (the choice, SARSA's update). The rare end of an episode (and the start of the
//! next, on the same or another world) is handled out of that straight line.
//!
//! The order of a lane's float operations is the scalar reference's ([`super::protocol`]),
//! and vector instructions round as the scalar ones do (no fused multiply-add is ever
//! formed), so the results are the same bits on every CPU; the tests check it on every game
//! and agent.

use crate::agents::{BitSet, Trace};
use crate::explore::Exploration;
use crate::noise::{DeltaEnv, Phase};
use crate::run::{RunResult, TargetCurve};

use super::generator::{Xoshiro128pp, unit_f32, unit_f64};
use super::policy::{Rule, decide, decide_lanes, top};
use super::protocol::{Learner, RunSetup, slots_at, slots_of, test_slots, update};
use super::sampler::{ACTIONS, EntryRow, Ground, Row4};

/// The streams of L lanes, word i of every lane side by side.
#[derive(Clone, Copy)]
struct Streams<const L: usize> {
    s: [[u32; L]; 4],
}

impl<const L: usize> Streams<L> {
    /// The next word of every lane (xoshiro128++, lane-wise).
    #[inline(always)]
    fn next(&mut self) -> [u32; L] {
        let [s0, s1, s2, s3] = &mut self.s;
        let mut out = [0; L];
        for l in 0..L {
            out[l] = s0[l].wrapping_add(s3[l]).rotate_left(7).wrapping_add(s0[l]);
            let t = s1[l] << 9;
            s2[l] ^= s0[l];
            s3[l] ^= s1[l];
            s1[l] ^= s2[l];
            s0[l] ^= s3[l];
            s2[l] ^= t;
            s3[l] = s3[l].rotate_left(11);
        }
        out
    }

    fn get(&self, l: usize) -> Xoshiro128pp {
        Xoshiro128pp {
            s: std::array::from_fn(|i| self.s[i][l]),
        }
    }

    fn set(&mut self, l: usize, g: Xoshiro128pp) {
        for i in 0..4 {
            self.s[i][l] = g.s[i];
        }
    }
}

/// Where a run is in its protocol.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Episode {
    Train { block: usize, e: usize },
    Test { block: usize, t: usize, j: usize },
}

/// What a lane's current episode does at each step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Training with the run's learner.
    Train(Learner),
    /// A test that learns (`sarsa-test-learning`): SARSA on the target, untraced.
    TestLearn(Learner),
    /// A greedy test on a target: no learning.
    Test,
}

impl Mode {
    /// The learner of an episode that learns.
    fn learner(self) -> Option<Learner> {
        match self {
            Mode::Train(l) | Mode::TestLearn(l) => Some(l),
            Mode::Test => None,
        }
    }
}

/// A run between its episodes: what the lanes need only when an episode ends (its Q table
/// and trace are the lane's while it runs).
struct RunState {
    /// The streams of training (0) and of each target's tests (1 + t), between episodes.
    streams: Vec<(Xoshiro128pp, Xoshiro128pp)>,
    episode: Episode,
    train_returns: Vec<f64>,
    train_truncated: u32,
    curves: Vec<TargetCurve>,
    /// The returns of the current block's tests on the current target so far.
    test_total: f64,
    steps: u64,
}

impl RunState {
    fn new(setup: &RunSetup) -> RunState {
        RunState {
            streams: std::iter::once((setup.agent_seed, setup.env_seed))
                .chain(setup.targets.iter().map(|t| (t.agent_seed, t.env_seed)))
                .map(|(x, y)| (Xoshiro128pp::seeded(x), Xoshiro128pp::seeded(y)))
                .collect(),
            episode: Episode::Train { block: 0, e: 0 },
            train_returns: Vec::with_capacity(
                setup.protocol.blocks * setup.protocol.train_episodes_per_block,
            ),
            train_truncated: 0,
            curves: setup
                .targets
                .iter()
                .map(|t| TargetCurve {
                    target: t.name.clone(),
                    scores: Vec::with_capacity(setup.protocol.blocks),
                    truncated: 0,
                })
                .collect(),
            test_total: 0.0,
            steps: 0,
        }
    }

    /// The episode after the current one, `None` when the run is over; books the current
    /// one's return and truncation.
    fn advance(&mut self, setup: &RunSetup, episode_return: f64, cut: bool) -> Option<Episode> {
        let p = setup.protocol;
        match self.episode {
            Episode::Train { block, e } => {
                self.train_returns.push(episode_return);
                self.train_truncated += cut as u32;
                if e + 1 < p.train_episodes_per_block {
                    Some(Episode::Train { block, e: e + 1 })
                } else {
                    Some(Episode::Test { block, t: 0, j: 0 })
                }
            }
            Episode::Test { block, t, j } => {
                self.test_total += episode_return;
                self.curves[t].truncated += cut as u32;
                if j + 1 < p.test_episodes {
                    return Some(Episode::Test { block, t, j: j + 1 });
                }
                let total = std::mem::take(&mut self.test_total);
                self.curves[t].scores.push(total / p.test_episodes as f64);
                if t + 1 < setup.targets.len() {
                    Some(Episode::Test {
                        block,
                        t: t + 1,
                        j: 0,
                    })
                } else if block + 1 < p.blocks {
                    Some(Episode::Train {
                        block: block + 1,
                        e: 0,
                    })
                } else {
                    None
                }
            }
        }
    }

    fn result(self, trace: Trace) -> RunResult {
        RunResult {
            targets: self.curves,
            train_returns: self.train_returns,
            train_truncated: self.train_truncated,
            visited_states: trace.visited_states,
            taken_rows: trace.taken_rows,
            steps: self.steps,
        }
    }
}

/// Where state s's Q slots start: 4·s for a dense layout (no load on the step's chain of
/// dependent loads), else `qbase[s]`.
#[inline(always)]
fn base(dense: bool, qbase: &[u32], s: usize) -> usize {
    if dense {
        ACTIONS * s
    } else {
        qbase[s] as usize
    }
}

fn no_trace() -> Trace {
    Trace {
        visited_states: BitSet::new(0),
        taken_rows: BitSet::new(0),
    }
}

/// The lanes: per lane, its run and what its current episode's steps read, side by side.
struct Lanes<'a, const L: usize> {
    setups: &'a [RunSetup<'a>],
    /// Per run, its state between episodes (`None` before it starts and after it ends).
    states: Vec<Option<RunState>>,
    results: Vec<Option<RunResult>>,
    /// The runs not yet started.
    queue: std::vec::IntoIter<usize>,
    /// The lane's run, while `running`.
    run: [usize; L],
    running: [bool; L],
    /// The lane's run's Q table and trace, while it runs.
    q: [Vec<f32>; L],
    trace: [Trace; L],
    // The current episode's constants.
    mode: [Mode; L],
    ground: [Ground<'a>; L],
    /// The world's rows, and its rows as [`Row4`] when a step reads them (noise-free
    /// worlds of 4-slot rows; else empty, and a step is the world's own).
    row_start: [&'a [u32]; L],
    rows4: [&'a [Row4]; L],
    /// The world's δ draw when its steps are that draw's ([`crate::noise::World::fixed_draw`]).
    draw: [Option<&'a DeltaEnv>; L],
    /// With a fixed δ draw, the world's rows as [`EntryRow`] (empty if it has none).
    entry_rows: [&'a [EntryRow]; L],
    qbase: [&'a [u32]; L],
    /// Whether the lane's `qbase` is 4·s ([`RunSetup::qbase_is_dense`]).
    dense: [bool; L],
    /// A test's target slots (`None` in training, and in a test that reads the training
    /// states' own slots).
    slots: [Option<&'a [[u32; ACTIONS]]>; L],
    alpha: [f32; L],
    gamma: [f32; L],
    max_steps: [u64; L],
    boltzmann: [bool; L],
    inv_temperature: [f32; L],
    epsilon: [f32; L],
    stream: [usize; L],
    // The episode so far.
    s: [u32; L],
    a: [u32; L],
    /// The Q slot the next update writes: the state's slot of the action taken (SARSA: of
    /// the remembered action).
    qa: [u32; L],
    step: [u64; L],
    ret: [f64; L],
    agent: Streams<L>,
    env: Streams<L>,
}

/// Runs `setups` in L lanes; results in their order. `None` if `should_stop` said stop (it
/// is polled whenever a lane takes a new run).
pub fn run_lanes<'a, const L: usize>(
    setups: &'a [RunSetup<'a>],
    should_stop: &dyn Fn() -> bool,
) -> Option<Vec<RunResult>> {
    let Some(first) = setups.first() else {
        return Some(Vec::new());
    };
    let mut lanes = Lanes::<L> {
        setups,
        states: (0..setups.len()).map(|_| None).collect(),
        results: (0..setups.len()).map(|_| None).collect(),
        queue: queue_order(setups).into_iter(),
        run: [0; L],
        running: [false; L],
        q: std::array::from_fn(|_| Vec::new()),
        trace: std::array::from_fn(|_| no_trace()),
        mode: [Mode::Test; L],
        ground: [first.train; L],
        row_start: [&[]; L],
        rows4: [&[]; L],
        draw: [None; L],
        entry_rows: [&[]; L],
        qbase: [&[]; L],
        dense: [false; L],
        slots: [None; L],
        alpha: [0.0; L],
        gamma: [0.0; L],
        max_steps: [0; L],
        boltzmann: [false; L],
        inv_temperature: [0.0; L],
        epsilon: [0.0; L],
        stream: [0; L],
        s: [0; L],
        a: [0; L],
        qa: [0; L],
        step: [0; L],
        ret: [0.0; L],
        agent: Streams { s: [[0; L]; 4] },
        env: Streams { s: [[0; L]; 4] },
    };
    for l in 0..L {
        if !lanes.take_next_run(l, should_stop)? {
            break;
        }
    }
    // The authors' SARSA decides twice a step.
    let authors = setups.iter().any(|s| s.learner == Learner::SarsaAuthors);
    pulp::Arch::new().dispatch(Iterate {
        lanes: &mut lanes,
        authors,
        should_stop,
    })?;
    Some(
        lanes
            .results
            .into_iter()
            .map(|r| r.expect("every run was run"))
            .collect(),
    )
}

/// The order in which the lanes take a job's runs: the Boltzmann learners first, then the
/// others, each in the job's order. The decisions compute the Boltzmann weights (four exps
/// a lane) whenever one lane explores by Boltzmann, so lanes that hold learners of one kind
/// spare them in the ε-greedy half of the job (a job holds every agent type of its layout).
/// Results do not depend on it: a run's results are the same in any lane at any time.
fn queue_order(setups: &[RunSetup]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..setups.len()).collect();
    order.sort_by_key(|&r| !matches!(setups[r].exploration, Exploration::Boltzmann(_)));
    order
}

/// [`Lanes::iterate`] as a `pulp` operation: inlined (a closure's body would not be) into
/// the function that `pulp` compiles for the CPU's SIMD level, so that the loop is.
struct Iterate<'l, 'a, const L: usize> {
    lanes: &'l mut Lanes<'a, L>,
    authors: bool,
    should_stop: &'l dyn Fn() -> bool,
}

impl<const L: usize> pulp::WithSimd for Iterate<'_, '_, L> {
    type Output = Option<()>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Option<()> {
        self.lanes.iterate(self.authors, self.should_stop)
    }
}

impl<'a, const L: usize> Lanes<'a, L> {
    /// Starts the next run of the queue in lane `l`; `Some(false)` if there is none left,
    /// `None` if `should_stop` said stop.
    fn take_next_run(&mut self, l: usize, should_stop: &dyn Fn() -> bool) -> Option<bool> {
        let Some(r) = self.queue.next() else {
            return Some(false);
        };
        if should_stop() {
            return None;
        }
        let setup = &self.setups[r];
        self.q[l] = setup.initial_q();
        self.trace[l] = setup.new_trace();
        self.states[r] = Some(RunState::new(setup));
        self.run[l] = r;
        self.running[l] = true;
        self.start(l);
        Some(true)
    }

    /// Starts the current episode of lane `l`'s run: its world, rule and streams, the start
    /// state and the first decision.
    fn start(&mut self, l: usize) {
        let r = self.run[l];
        let setups = self.setups;
        let setup = &setups[r];
        let st = self.states[r].as_mut().expect("a running lane has its run");
        let (rule, stream) = match st.episode {
            Episode::Train { block, e } => {
                let index = block * setup.protocol.train_episodes_per_block + e;
                if let Some(noise) = setup.train_noise {
                    noise.begin(Phase::Train, index as u64);
                }
                self.trace[l].visited_states.insert(0);
                self.mode[l] = Mode::Train(setup.learner);
                self.ground[l] = setup.train;
                self.qbase[l] = &setup.qbase;
                self.dense[l] = setup.qbase_is_dense;
                self.slots[l] = None;
                (setup.train_rule(index), 0)
            }
            Episode::Test { block, t, j } => {
                let target = &setup.targets[t];
                if let Some(noise) = target.noise {
                    noise.begin(
                        Phase::Test,
                        (block * setup.protocol.test_episodes + j) as u64,
                    );
                }
                self.ground[l] = target.ground;
                self.slots[l] = target.slots.as_deref();
                match &target.learn {
                    None => {
                        self.mode[l] = Mode::Test;
                        self.qbase[l] = &setup.qbase;
                        self.dense[l] = setup.qbase_is_dense;
                        (Rule::GREEDY, 1 + t)
                    }
                    Some(bases) => {
                        self.mode[l] = Mode::TestLearn(setup.learner);
                        self.qbase[l] = bases;
                        self.dense[l] = false;
                        (setup.test_learning_rule(block), 1 + t)
                    }
                }
            }
        };
        let ground = self.ground[l];
        self.row_start[l] = &ground.table.row_start;
        self.draw[l] = ground.world.fixed_draw();
        self.entry_rows[l] = if self.draw[l].is_some() {
            &ground.table.entry_rows
        } else {
            &[]
        };
        self.rows4[l] = if ground.world.noise.is_none() {
            &ground.table.rows4
        } else {
            &[]
        };
        self.alpha[l] = setup.alpha;
        self.gamma[l] = setup.gamma;
        self.max_steps[l] = setup.max_steps as u64;
        self.boltzmann[l] = rule.boltzmann;
        self.inv_temperature[l] = rule.inv_temperature;
        self.epsilon[l] = rule.epsilon;
        self.stream[l] = stream;
        let (mut ag, ev) = st.streams[stream];
        self.env.set(l, ev);
        let q = &self.q[l];
        let values = match self.mode[l] {
            Mode::Test => test_slots(q, self.slots[l], self.qbase[l], 0),
            Mode::Train(_) | Mode::TestLearn(_) => slots_at(q, self.qbase[l][0] as usize),
        };
        let first = decide(
            values,
            self.ground[l].table.n_legal[0] as u32,
            rule,
            ag.pair(),
        );
        self.agent.set(l, ag);
        self.s[l] = 0;
        self.a[l] = first;
        self.qa[l] = self.qbase[l][0] + first;
        self.step[l] = 0;
        self.ret[l] = 0.0;
    }

    /// Lane `l`'s episode has ended: book it, and start its run's next episode, or the
    /// queue's next run, or leave the lane idle. `None` if `should_stop` said stop.
    fn end_episode(&mut self, l: usize, cut: bool, should_stop: &dyn Fn() -> bool) -> Option<()> {
        let r = self.run[l];
        let setups = self.setups;
        let setup = &setups[r];
        let st = self.states[r].as_mut().expect("a running lane has its run");
        st.streams[self.stream[l]] = (self.agent.get(l), self.env.get(l));
        st.steps += self.step[l];
        if let Some(episode) = st.advance(setup, self.ret[l], cut) {
            st.episode = episode;
            self.start(l);
            return Some(());
        }
        let done = self.states[r].take().expect("a finished run has its state");
        let trace = std::mem::replace(&mut self.trace[l], no_trace());
        self.results[r] = Some(done.result(trace));
        self.running[l] = false;
        self.take_next_run(l, should_stop).map(|_| ())
    }

    /// Iterations until every lane is idle. `None` if `should_stop` said stop.
    #[inline(always)]
    fn iterate(&mut self, authors: bool, should_stop: &dyn Fn() -> bool) -> Option<()> {
        // The phases' results, per lane.
        let mut row = [0usize; L];
        let mut next = [0u32; L];
        let mut reward = [0.0f32; L];
        let mut done = [false; L];
        let mut decides = [false; L];
        let mut slot = [[0.0f32; L]; ACTIONS];
        let mut legal = [0u32; L];
        while self.running.iter().any(|&x| x) {
            let e1 = self.env.next();
            let e2 = self.env.next();
            // Phase 1, step: the successor of every lane's state and action (noise-free 4-slot
            // rows read here, as `Table::standard` does, with the successor's legal actions;
            // on a fixed δ draw, first where every lane's uniform falls on its row's mass,
            // then the rest of the step).
            let mut scaled = [0.0f64; L];
            for l in 0..L {
                if !self.running[l] {
                    continue;
                }
                let here = self.s[l] as usize;
                row[l] = self.row_start[l][here] as usize + self.a[l] as usize;
                if let Some(slots) = self.rows4[l].get(row[l]) {
                    let x = unit_f32(e1[l]);
                    let k = slots
                        .bound
                        .iter()
                        .map(|&b| (b <= x) as usize)
                        .sum::<usize>();
                    let n = slots.next[k];
                    (next[l], reward[l], done[l]) = (n.state(), slots.reward[k], n.terminal());
                    legal[l] = n.n_legal();
                } else if let Some(draw) = self.draw[l] {
                    scaled[l] = draw.scaled_uniform(row[l], unit_f64(e1[l], e2[l]));
                } else {
                    let g = &self.ground[l];
                    let (n, r, d) = g.step(here, row[l], (e1[l], e2[l]));
                    (next[l], reward[l], done[l]) = (n, r, d);
                    legal[l] = g.table.n_legal[n as usize] as u32;
                }
            }
            for l in 0..L {
                if let (true, Some(draw)) = (self.running[l], self.draw[l]) {
                    // On a standard successor (the walk over the row's probabilities by
                    // its thresholds), or on the noise.
                    let standard = draw.standard_uniform(scaled[l]);
                    if let (Some(x), Some(entries)) = (standard, self.entry_rows[l].get(row[l])) {
                        let k = entries.pick(x);
                        let p = entries.next[k];
                        (next[l], reward[l], done[l]) =
                            (p.state(), entries.reward[k], p.terminal());
                        legal[l] = p.n_legal();
                        continue;
                    }
                    let g = &self.ground[l];
                    let (n, r, d) =
                        g.world
                            .play_scaled(draw, self.s[l] as usize, row[l], scaled[l]);
                    (next[l], reward[l], done[l]) = (n as u32, r as f32, d);
                    legal[l] = g.table.n_legal[n] as u32;
                }
            }
            // Phase 2, learn: the trace, Q-learning's update (before the successor's slots
            // are read, so that the next decision sees it), SARSA's update of an episode's
            // last step; the successor's Q slots.
            for l in 0..L {
                if !self.running[l] {
                    decides[l] = false;
                    continue;
                }
                let nx = next[l] as usize;
                let r = reward[l];
                self.ret[l] += r as f64;
                self.step[l] += 1;
                let capped = self.step[l] == self.max_steps[l];
                let q = &mut self.q[l];
                let values = match self.mode[l] {
                    Mode::Test => {
                        decides[l] = !done[l] && !capped;
                        match self.slots[l] {
                            None => slots_at(q, base(self.dense[l], self.qbase[l], nx)),
                            Some(slots) => slots_of(q, &slots[nx]),
                        }
                    }
                    mode @ (Mode::Train(learner) | Mode::TestLearn(learner)) => {
                        if let Mode::Train(_) = mode {
                            let trace = &mut self.trace[l];
                            trace.taken_rows.insert(row[l]);
                            trace.visited_states.insert(nx);
                        }
                        let b2 = base(self.dense[l], self.qbase[l], nx);
                        let qa = self.qa[l] as usize;
                        if learner == Learner::QLearning {
                            let bootstrap = if done[l] { 0.0 } else { top(slots_at(q, b2)) };
                            update(&mut q[qa], self.alpha[l], r + self.gamma[l] * bootstrap);
                            decides[l] = !done[l] && !capped;
                        } else {
                            // SARSA bootstraps on the next decision, even at the step cap.
                            decides[l] = !done[l];
                            if done[l] {
                                update(&mut q[qa], self.alpha[l], r);
                            }
                        }
                        slots_at(q, b2)
                    }
                };
                for k in 0..ACTIONS {
                    slot[k][l] = values[k];
                }
                self.s[l] = nx as u32;
            }
            // Phase 3, decide: all lanes at once, from each lane's words (a lane that does
            // not decide ignores its own).
            let before = self.agent.s;
            let u1 = self.agent.next();
            let u2 = self.agent.next();
            let after2 = self.agent.s;
            // (Calls, not a closure: a closure's body is not inlined into the loop, and
            // would be compiled without the loop's SIMD level.)
            let first = decide_lanes(
                &slot,
                &legal,
                &self.boltzmann,
                &self.inv_temperature,
                &self.epsilon,
                &u1,
                &u2,
            );
            let mut second = [0u32; L];
            let mut after4 = after2;
            if authors {
                let u3 = self.agent.next();
                let u4 = self.agent.next();
                after4 = self.agent.s;
                second = decide_lanes(
                    &slot,
                    &legal,
                    &self.boltzmann,
                    &self.inv_temperature,
                    &self.epsilon,
                    &u3,
                    &u4,
                );
            }
            // Phase 4, take: the decision; SARSA's update. Each lane keeps the agent words
            // its decisions used.
            let mut four = [false; L];
            for (l, four) in four.iter_mut().enumerate() {
                *four = self.mode[l].learner() == Some(Learner::SarsaAuthors);
            }
            // A select per word and lane (which vectorises), not a lane's choice of arrays.
            for (i, words) in self.agent.s.iter_mut().enumerate() {
                for l in 0..L {
                    words[l] = match (decides[l], four[l]) {
                        (false, _) => before[i][l],
                        (true, false) => after2[i][l],
                        (true, true) => after4[i][l],
                    };
                }
            }
            for l in 0..L {
                if !decides[l] {
                    continue;
                }
                self.a[l] = first[l];
                let remembered = match self.mode[l].learner() {
                    // A test learns nothing (and its states are the target's).
                    None => continue,
                    Some(Learner::QLearning) => first[l],
                    Some(learner) => {
                        let remembered = if learner == Learner::SarsaAuthors {
                            second[l]
                        } else {
                            first[l]
                        };
                        update(
                            &mut self.q[l][self.qa[l] as usize],
                            self.alpha[l],
                            reward[l] + self.gamma[l] * slot[remembered as usize][l],
                        );
                        remembered
                    }
                };
                self.qa[l] =
                    base(self.dense[l], self.qbase[l], self.s[l] as usize) as u32 + remembered;
            }
            // The ends of episodes.
            for (l, &done) in done.iter().enumerate() {
                if !self.running[l] {
                    continue;
                }
                let capped = self.step[l] == self.max_steps[l];
                if done || capped {
                    self.end_episode(l, capped && !done, should_stop)?;
                }
            }
        }
        Some(())
    }
}
