//! The authors' SARSA update (`sarsa-update`, SPEC 8.2): the action it bootstraps on is a
//! second, independent draw, not the action taken.
//!
//! In state s' the agent draws a1 ~ π(·|s') and executes it; the update of the previous pair
//! (s, a) draws a2 ~ π(·|s') again, independently, and remembers a2 as the previous action:
//!
//!   Q(s,a)   ← Q(s,a)   + α [ r  + γ Q(s',a2)  − Q(s,a)  ],   a1 executed in s', a2 remembered,
//!   Q(s',a2) ← Q(s',a2) + α [ r' + γ Q(s'',a3) − Q(s',a2) ],  r', s'' produced by executing a1,
//!
//! a3 again a fresh draw in s''; the target is r alone where the episode ends. Both draws in
//! s' see Q before the update (a1 first, then a2, from the agent's stream). At the start
//! state there is no update, so the first remembered pair is the executed one.

use crate::agents::{Episode, EpisodeOutcome, OwnRows, QKeys, Streams, Trace};

/// Runs one training episode from the start state, updating `q` in place.
pub fn train_episode(
    q: &mut [f64],
    ep: &Episode,
    rng: &mut Streams,
    trace: &mut Trace,
) -> EpisodeOutcome {
    train_episode_keyed(q, ep, &OwnRows, rng, trace)
}

/// [`train_episode`] with the Q values of a state found through `keys`: `executed` is the
/// offset of the action taken in s, `qa` the Q entry of the remembered pair.
pub fn train_episode_keyed<K: QKeys>(
    q: &mut [f64],
    ep: &Episode,
    keys: &K,
    rng: &mut Streams,
    trace: &mut Trace,
) -> EpisodeOutcome {
    let mdp = ep.world.mdp;
    let explore = &ep.agent.exploration;
    let (alpha, gamma) = (ep.agent.alpha, ep.agent.gamma);
    let mut s = 0;
    let mut ret = 0.0;
    trace.visited_states.insert(s);
    let keyed = keys.rows(mdp, s);
    let mut executed = explore.choose(&q[keyed.clone()], ep.index, &mut rng.agent);
    let mut qa = keyed.start + executed;
    for step in 1..=ep.max_steps {
        let row = mdp.rows(s).start + executed;
        let (s_next, r, done) = ep.world.play(s, row, &mut rng.env);
        trace.taken_rows.insert(row);
        trace.visited_states.insert(s_next);
        ret += r;

        if done {
            q[qa] += alpha * (r - q[qa]);
            return EpisodeOutcome {
                ret,
                steps: step,
                truncated: false,
            };
        }
        let keyed = keys.rows(mdp, s_next);
        let a1 = explore.choose(&q[keyed.clone()], ep.index, &mut rng.agent);
        let a2 = explore.choose(&q[keyed.clone()], ep.index, &mut rng.agent);
        let qa2 = keyed.start + a2;

        q[qa] += alpha * (r + gamma * q[qa2] - q[qa]);

        s = s_next;
        (executed, qa) = (a1, qa2);
    }
    EpisodeOutcome {
        ret,
        steps: ep.max_steps,
        truncated: true,
    }
}
