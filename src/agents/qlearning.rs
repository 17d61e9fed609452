//! Tabular Q-learning (Watkins): off-policy, bootstraps on the best next action.
//!
//!   Q(s,a) ← Q(s,a) + α [ r + γ max_a' Q(s',a') − Q(s,a) ],   max_a' Q(s',·) = 0 if the
//!   episode ends at s'.

use crate::agents::{Episode, EpisodeOutcome, OwnRows, QKeys, Streams, Trace, max_q};

/// Runs one training episode from the start state, updating `q` in place.
pub fn train_episode(
    q: &mut [f64],
    ep: &Episode,
    rng: &mut Streams,
    trace: &mut Trace,
) -> EpisodeOutcome {
    train_episode_keyed(q, ep, &OwnRows, rng, trace)
}

/// [`train_episode`] with the Q values of a state found through `keys` (`qa` is the entry of
/// the pair (s, a), `row` the MDP row that is taken).
pub fn train_episode_keyed<K: QKeys>(
    q: &mut [f64],
    ep: &Episode,
    keys: &K,
    rng: &mut Streams,
    trace: &mut Trace,
) -> EpisodeOutcome {
    let mdp = ep.world.mdp;
    let (alpha, gamma) = (ep.agent.alpha, ep.agent.gamma);
    let mut s = 0;
    let mut ret = 0.0;
    trace.visited_states.insert(s);
    for step in 1..=ep.max_steps {
        let keyed = keys.rows(mdp, s);
        let i = ep
            .agent
            .exploration
            .choose(&q[keyed.clone()], ep.index, &mut rng.agent);
        let (row, qa) = (mdp.rows(s).start + i, keyed.start + i);
        let (s_next, r, done) = ep.world.play(s, row, &mut rng.env);
        trace.taken_rows.insert(row);
        trace.visited_states.insert(s_next);

        let next = if done {
            0.0
        } else {
            max_q(q, keys.rows(mdp, s_next))
        };
        q[qa] += alpha * (r + gamma * next - q[qa]);

        ret += r;
        s = s_next;
        if done {
            return EpisodeOutcome {
                ret,
                steps: step,
                truncated: false,
            };
        }
    }
    EpisodeOutcome {
        ret,
        steps: ep.max_steps,
        truncated: true,
    }
}
