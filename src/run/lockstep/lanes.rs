//! The lockstep engine proper: `L` runs at once, one step of every lane per iteration.
//!
//! A job's runs fill the lanes; a lane whose run finishes takes the next one, so lanes stay
//! busy however unevenly episodes end. Each lane has its own run's Q table, streams and
//! state; what is shared is the loop. The streams of all lanes advance together (an
//! iteration draws two environment words and four agent words in every lane, eight lanes
//! per AVX2 register) and a lane then keeps as many agent words as its decisions used
//! (0, 2 or 4): a lane's streams advance exactly as the scalar reference's, whichever lane
//! it is. Per lane, an iteration is: the step of the chosen action, the Q update, the next
//! decision; the rare end of an episode (and the start of the next, on the same or another
//! world) is handled out of the loop's straight line.
//!
//! The order of a lane's float operations is the scalar reference's ([`super::protocol`]),
//! so the results are the same bits; the tests check it on every game and agent.

use crate::agents::Trace;
use crate::noise::Phase;
use crate::run::{RunResult, TargetCurve};

use super::generator::Xoshiro128pp;
use super::policy::{Rule, decide, top};
use super::protocol::{Learner, RunSetup, slots_at, slots_of, update};
use super::sampler::{ACTIONS, Ground};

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

/// A run in progress.
struct RunState {
    q: Vec<f32>,
    trace: Trace,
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

/// What a lane's current episode plays.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    ground: Ground<'a>,
    rule: Rule,
    /// `None` in training; a target's Q slots in a test.
    test: Option<&'a [[u32; ACTIONS]]>,
    stream: usize,
}

/// Runs `setups` in L lanes; results in their order. `None` if `should_stop` said stop (it
/// is polled whenever a lane takes a new run).
pub fn run_lanes<'a, const L: usize>(
    setups: &'a [RunSetup<'a>],
    should_stop: &dyn Fn() -> bool,
) -> Option<Vec<RunResult>> {
    let mut states: Vec<Option<RunState>> = (0..setups.len()).map(|_| None).collect();
    let mut results: Vec<Option<RunResult>> = (0..setups.len()).map(|_| None).collect();
    let mut queue = 0..setups.len();
    let mut run = [usize::MAX; L];
    let mut ctx: [Option<Ctx<'a>>; L] = [None; L];
    let (mut s, mut a, mut qa, mut step) = ([0u32; L], [0u32; L], [0u32; L], [0u32; L]);
    let mut ret = [0.0f64; L];
    let mut agent = Streams::<L> { s: [[0; L]; 4] };
    let mut env = Streams::<L> { s: [[0; L]; 4] };

    // Starts the current episode of run `r` in lane `l`: its world, rule and streams, the
    // start state and the first decision.
    let start = |l: usize,
                 r: usize,
                 st: &mut RunState,
                 ctx: &mut [Option<Ctx<'a>>; L],
                 agent: &mut Streams<L>,
                 env: &mut Streams<L>,
                 s: &mut [u32; L],
                 a: &mut [u32; L],
                 qa: &mut [u32; L]| {
        let setup = &setups[r];
        let c = match st.episode {
            Episode::Train { block, e } => {
                let index = block * setup.protocol.train_episodes_per_block + e;
                if let Some(noise) = setup.train_noise {
                    noise.begin(Phase::Train, index as u64);
                }
                st.trace.visited_states.insert(0);
                Ctx {
                    ground: setup.train,
                    rule: setup.train_rule(index),
                    test: None,
                    stream: 0,
                }
            }
            Episode::Test { block, t, j } => {
                let target = &setup.targets[t];
                if let Some(noise) = target.noise {
                    noise.begin(
                        Phase::Test,
                        (block * setup.protocol.test_episodes + j) as u64,
                    );
                }
                Ctx {
                    ground: target.ground,
                    rule: Rule::GREEDY,
                    test: Some(&target.slots),
                    stream: 1 + t,
                }
            }
        };
        let (mut ag, ev) = st.streams[c.stream];
        env.set(l, ev);
        let values = match c.test {
            None => slots_at(&st.q, setup.qbase[0] as usize),
            Some(slots) => slots_of(&st.q, &slots[0]),
        };
        let first = decide(values, c.ground.table.n_legal[0] as u32, c.rule, ag.pair());
        agent.set(l, ag);
        s[l] = 0;
        a[l] = first;
        qa[l] = setup.qbase[0] + first;
        ctx[l] = Some(c);
    };
    let fresh = |setup: &RunSetup| RunState {
        q: setup.initial_q(),
        trace: setup.new_trace(),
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
    };

    for (l, lane_run) in run.iter_mut().enumerate() {
        let Some(r) = queue.next() else { break };
        if should_stop() {
            return None;
        }
        let st = states[r].insert(fresh(&setups[r]));
        *lane_run = r;
        start(
            l, r, st, &mut ctx, &mut agent, &mut env, &mut s, &mut a, &mut qa,
        );
    }

    let mut ended = [false; L];
    let mut truncated = [false; L];
    // The decision inputs of every lane, side by side.
    let mut slot = [[0.0f32; L]; ACTIONS];
    let mut legal = [0u32; L];
    let mut boltzmann = [false; L];
    let mut inv_temperature = [0.0f32; L];
    let mut epsilon = [0.0f32; L];
    // The authors' SARSA decides twice a step.
    let authors = setups.iter().any(|s| s.learner == Learner::SarsaAuthors);
    while run.iter().any(|&r| r != usize::MAX) {
        let e1 = env.next();
        let e2 = env.next();
        let before = agent.s;
        let u1 = agent.next();
        let u2 = agent.next();
        let after2 = agent.s;
        let u3 = agent.next();
        let u4 = agent.next();
        let after4 = agent.s;
        // Pass 1, lane by lane: the step, the Q-learning update, the next state's slots.
        let mut used = [0u8; L];
        let mut decides = [false; L];
        let mut reward = [0.0f32; L];
        for l in 0..L {
            let Some(c) = &ctx[l] else { continue };
            let setup = &setups[run[l]];
            let st = states[run[l]].as_mut().expect("a running lane has its run");
            let table = c.ground.table;
            let here = s[l] as usize;
            let row = table.row_start[here] as usize + a[l] as usize;
            let (next, r, done) = c.ground.step(here, row, (e1[l], e2[l]));
            let next = next as usize;
            ret[l] += r as f64;
            step[l] += 1;
            reward[l] = r;
            let capped = step[l] as usize == setup.max_steps;
            let values = match c.test {
                Some(slots) => {
                    decides[l] = !done && !capped;
                    slots_of(&st.q, &slots[next])
                }
                None => {
                    st.trace.taken_rows.insert(row);
                    st.trace.visited_states.insert(next);
                    let q = &mut st.q;
                    let b2 = setup.qbase[next] as usize;
                    if setup.learner == Learner::QLearning {
                        let b = setup.qbase[here] as usize;
                        let bootstrap = if done { 0.0 } else { top(slots_at(q, b2)) };
                        update(
                            &mut q[b + a[l] as usize],
                            setup.alpha,
                            r + setup.gamma * bootstrap,
                        );
                        decides[l] = !done && !capped;
                    } else {
                        // SARSA bootstraps on the next decision, even at the step cap.
                        decides[l] = !done;
                        if done {
                            update(&mut q[qa[l] as usize], setup.alpha, r);
                        }
                    }
                    // Read after a Q-learning update: the next decision sees it.
                    slots_at(q, b2)
                }
            };
            for k in 0..ACTIONS {
                slot[k][l] = values[k];
            }
            legal[l] = table.n_legal[next] as u32;
            boltzmann[l] = c.rule.boltzmann;
            inv_temperature[l] = c.rule.inv_temperature;
            epsilon[l] = c.rule.epsilon;
            s[l] = next as u32;
            ended[l] = done || capped;
            truncated[l] = capped && !done;
        }
        // Pass 2, all lanes at once (straight-line code the compiler can vectorise): the
        // decisions, from each lane's words; a lane that does not decide ignores its own.
        let mut first = [0u32; L];
        let mut second = [0u32; L];
        let rule = |l: usize| Rule {
            boltzmann: boltzmann[l],
            inv_temperature: inv_temperature[l],
            epsilon: epsilon[l],
        };
        let values = |l: usize| std::array::from_fn(|k| slot[k][l]);
        for l in 0..L {
            first[l] = decide(values(l), legal[l], rule(l), (u1[l], u2[l]));
        }
        if authors {
            for l in 0..L {
                second[l] = decide(values(l), legal[l], rule(l), (u3[l], u4[l]));
            }
        }
        // Pass 3, lane by lane: take the decision; SARSA's update.
        for l in 0..L {
            if !decides[l] {
                continue;
            }
            let c = ctx[l].as_ref().expect("a deciding lane is running");
            let setup = &setups[run[l]];
            a[l] = first[l];
            used[l] = 2;
            if c.test.is_some() || setup.learner == Learner::QLearning {
                continue;
            }
            let remembered = if setup.learner == Learner::SarsaAuthors {
                used[l] = 4;
                second[l]
            } else {
                first[l]
            };
            let st = states[run[l]].as_mut().expect("a running lane has its run");
            update(
                &mut st.q[qa[l] as usize],
                setup.alpha,
                reward[l] + setup.gamma * slot[remembered as usize][l],
            );
            qa[l] = setup.qbase[s[l] as usize] + remembered;
        }
        // Each lane keeps the agent words its decisions used.
        for i in 0..4 {
            for l in 0..L {
                agent.s[i][l] = match used[l] {
                    0 => before[i][l],
                    2 => after2[i][l],
                    _ => after4[i][l],
                };
            }
        }
        for l in 0..L {
            if !std::mem::take(&mut ended[l]) {
                continue;
            }
            let c = ctx[l].expect("an ended lane was running");
            let r = run[l];
            let setup = &setups[r];
            let p = setup.protocol;
            let st = states[r].as_mut().expect("a running lane has its run");
            st.streams[c.stream] = (agent.get(l), env.get(l));
            st.steps += step[l] as u64;
            let cut = std::mem::take(&mut truncated[l]);
            let episode_return = ret[l];
            (ret[l], step[l]) = (0.0, 0);
            let following = match st.episode {
                Episode::Train { block, e } => {
                    st.train_returns.push(episode_return);
                    st.train_truncated += cut as u32;
                    if e + 1 < p.train_episodes_per_block {
                        Some(Episode::Train { block, e: e + 1 })
                    } else {
                        Some(Episode::Test { block, t: 0, j: 0 })
                    }
                }
                Episode::Test { block, t, j } => {
                    st.test_total += episode_return;
                    st.curves[t].truncated += cut as u32;
                    if j + 1 < p.test_episodes {
                        Some(Episode::Test { block, t, j: j + 1 })
                    } else {
                        let total = std::mem::take(&mut st.test_total);
                        st.curves[t].scores.push(total / p.test_episodes as f64);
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
            };
            if let Some(episode) = following {
                st.episode = episode;
                start(
                    l, r, st, &mut ctx, &mut agent, &mut env, &mut s, &mut a, &mut qa,
                );
                continue;
            }
            let done = states[r].take().expect("a finished run has its state");
            results[r] = Some(RunResult {
                targets: done.curves,
                train_returns: done.train_returns,
                train_truncated: done.train_truncated,
                visited_states: done.trace.visited_states,
                taken_rows: done.trace.taken_rows,
                steps: done.steps,
            });
            ctx[l] = None;
            run[l] = usize::MAX;
            if let Some(next) = queue.next() {
                if should_stop() {
                    return None;
                }
                let st = states[next].insert(fresh(&setups[next]));
                run[l] = next;
                start(
                    l, next, st, &mut ctx, &mut agent, &mut env, &mut s, &mut a, &mut qa,
                );
            }
        }
    }
    Some(
        results
            .into_iter()
            .map(|r| r.expect("every run was run"))
            .collect(),
    )
}
