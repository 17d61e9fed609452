//! Tabular SARSA: on-policy, bootstraps on the action actually taken next.
//!
//!   Q(s,a) ← Q(s,a) + α [ r + γ Q(s',a') − Q(s,a) ],   a' chosen in s' by the same rule,
//!   and Q(s',a') = 0 if the episode ends at s'.
//!
//! a' is chosen before the update and then taken, so the update uses the real next action.
//! When the step cap cuts the episode, the last update still bootstraps on the chosen a'.
//! (The authors' update, with a second draw, is `sarsa_authors`.)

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

/// [`train_episode`] with the Q values of a state found through `keys`: `i` is the chosen
/// action's offset among the state's actions, `qa` its Q entry.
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
    let mut i = explore.choose(&q[keyed.clone()], ep.index, &mut rng.agent);
    let mut qa = keyed.start + i;
    for step in 1..=ep.max_steps {
        let row = mdp.rows(s).start + i;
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
        let i_next = explore.choose(&q[keyed.clone()], ep.index, &mut rng.agent);
        let qa_next = keyed.start + i_next;

        q[qa] += alpha * (r + gamma * q[qa_next] - q[qa]);

        s = s_next;
        (i, qa) = (i_next, qa_next);
    }
    EpisodeOutcome {
        ret,
        steps: ep.max_steps,
        truncated: true,
    }
}
