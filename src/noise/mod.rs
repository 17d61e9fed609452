//! Noise injection: δ-environments (SPEC 4).
//!
//! For a row (s, a) with standard successor probabilities p(s'|s,a) over the |S| = n states,
//!
//!   T_δ(s'|s,a) = ( n·p(s'|s,a) + |δ(s,a,s')| ) / ( n + Σ_j |δ(s,a,j)| ),  δ ~ Normal(0, σ).
//!
//! The n·|rows| noise values (41 M for Pong p2) are never stored. Each value is regenerated
//! on demand from counter-based seeds, by one of two generators ([`Generator`]): the block
//! generator ([`blocks`]: a PCG stream per row and block of 32 states, the sequential
//! engine's) or the hashed one ([`hashed`]: a hash per value, the lockstep engine's). At
//! build time a draw keeps only per-row summaries: the row's sum of |δ|, and the block sums
//! or the row's largest value. A sample then is exact: draw u uniform on [0, n + Σ|δ|);
//! below n it picks a standard successor by p; above, the generator picks the state by its
//! |δ| (regenerating part of a block, or by rejection). Everything is a pure function of
//! (generator, MDP identity, σ, seed); δ = σ·z with one unit draw z per (MDP, seed).
//!
//! Two variants of SPEC 8 live here too: [`Sign::Clipped`] (`signed-noise`: max(δ, 0) in
//! place of |δ|, from the same z) and [`EpisodeNoise`] (`noise-per-episode`: a fresh draw
//! for every episode, regenerated lazily row by row). A [`World`] step plays a sampled jump
//! through [`PacmanJump`] under `jump`.

use std::sync::Arc;

use rand::RngExt;

use crate::jump::PacmanJump;
use crate::mdp::Mdp;
use crate::seed::{self, stream};
use crate::sigma::Sigma;

mod blocks;
mod hashed;

pub use blocks::BLOCK;
use blocks::Blocks;
use hashed::Hashed;

/// Which generator draws a δ draw's unit values. SPEC 4 fixes their law (independent
/// half-normal values, a pure function of (MDP identity, seed)), not the generator; the two
/// give other values for the same (MDP, seed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Generator {
    /// PCG streams by blocks of 32 states, ziggurat normals ([`blocks`]): the sequential and
    /// DQN engines', and the default of every world built outside the lockstep engine.
    #[default]
    Blocks,
    /// A hash per value, and landings by rejection ([`hashed`]): the lockstep engine's.
    Hashed,
}

/// A draw's values, regenerated on demand by its generator, and what it keeps per row
/// besides the row's sum (its summary, [`Source::summary_len`] values a row): the block
/// generator its block sums, the hashed one the row's largest value.
#[derive(Debug, Clone, Copy)]
enum Source {
    Blocks(Blocks),
    Hashed(Hashed),
}

impl Source {
    fn new(generator: Generator, key: u64, n_states: usize, sign: Sign) -> Source {
        match generator {
            Generator::Blocks => Source::Blocks(Blocks::new(key, n_states, sign)),
            Generator::Hashed => Source::Hashed(Hashed::new(key, n_states, sign)),
        }
    }

    /// The same generator under another key (a per-episode draw's next episode).
    fn rekey(&mut self, key: u64) {
        match self {
            Source::Blocks(b) => b.key = seed::Prefix::of(&[key]),
            Source::Hashed(h) => h.key = key,
        }
    }

    fn n_states(&self) -> usize {
        match self {
            Source::Blocks(b) => b.n_states,
            Source::Hashed(h) => h.n_states,
        }
    }

    fn sign(&self) -> Sign {
        match self {
            Source::Blocks(b) => b.sign,
            Source::Hashed(h) => h.sign,
        }
    }

    fn summary_len(&self) -> usize {
        match self {
            Source::Blocks(b) => b.n_blocks,
            Source::Hashed(_) => 1,
        }
    }

    /// Rows `first .. first + sums.len()`: each row's sum into `sums`, its summary into
    /// `summary`. Cost: one value per (row, state).
    fn summarise(&self, first: usize, sums: &mut [f64], summary: &mut [f64]) {
        match self {
            Source::Blocks(b) => {
                let rows = sums.iter_mut().zip(summary.chunks_exact_mut(b.n_blocks));
                for (i, (sum, cum)) in rows.enumerate() {
                    *sum = b.cumulate(first + i, cum);
                }
            }
            Source::Hashed(h) => h.summarise(first, sums, summary),
        }
    }

    /// The state a landing on row r's noise picks, for v uniform on [0, total] (the row's
    /// sum): the state whose interval of the running sum holds v, or (hashed) a state drawn
    /// by rejection from v's bits.
    #[inline]
    fn locate(&self, summary: &[f64], total: f64, r: usize, v: f64) -> usize {
        match self {
            Source::Blocks(b) => b.locate(summary, total, r, v),
            Source::Hashed(h) => h.land(r, summary[0], total, v.to_bits()),
        }
    }

    /// σ times row r's values, all states (brute force).
    fn row(&self, sigma: f64, r: usize, out: &mut Vec<f64>) {
        match self {
            Source::Blocks(b) => b.row(sigma, r, out),
            Source::Hashed(h) => h.row(r, sigma, out),
        }
    }
}

/// How a unit normal variate z becomes a noise value: |z| (the authors' code and our
/// default, SPEC 4) or max(z, 0) (`signed-noise`, SPEC 8.9: the paper's signed δ with the
/// negative entries clipped at 0 before normalising). Both read the same z, so a clipped
/// δ-environment shares its positive entries with the |δ| one of the same (MDP, seed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Sign {
    #[default]
    Abs,
    Clipped,
}

impl Sign {
    #[inline]
    fn apply(self, z: f64) -> f64 {
        match self {
            Sign::Abs => z.abs(),
            Sign::Clipped => z.max(0.0),
        }
    }
}

/// One draw of |z| (or max(z, 0)), z ~ Normal(0, 1), for every (row, state) of an MDP, kept
/// as sums only. δ = σ·z, so one unit draw serves every σ of the same (MDP, seed): the σ
/// levels of a target are common-random-number variants of each other.
#[derive(Debug, Clone)]
pub struct UnitNoise {
    pub seed: u64,
    source: Source,
    /// Σ_j x(r, j) per row.
    row_sum: Vec<f64>,
    /// Per row, its summary (`source.summary_len()` values a row).
    summary: Vec<f64>,
}

impl UnitNoise {
    /// Draws the unit noise |z| of `mdp` for `seed` by the block generator: one normal
    /// variate per (row, state).
    pub fn new(mdp: &Mdp, seed: u64) -> UnitNoise {
        UnitNoise::with_sign(mdp, seed, Sign::Abs, Generator::Blocks)
    }

    /// The unit noise of `mdp` for `seed` by `generator`, with the values made positive by
    /// `sign`.
    pub fn with_sign(mdp: &Mdp, seed: u64, sign: Sign, generator: Generator) -> UnitNoise {
        let key = seed::derive(&[stream::NOISE, mdp.identity, seed]);
        let source = Source::new(generator, key, mdp.n_states(), sign);
        let mut summary = vec![0.0; mdp.n_rows() * source.summary_len()];
        let mut row_sum = vec![0.0; mdp.n_rows()];
        source.summarise(0, &mut row_sum, &mut summary);
        UnitNoise {
            seed,
            source,
            row_sum,
            summary,
        }
    }

    pub fn sign(&self) -> Sign {
        self.source.sign()
    }

    pub fn generator(&self) -> Generator {
        match self.source {
            Source::Blocks(_) => Generator::Blocks,
            Source::Hashed(_) => Generator::Hashed,
        }
    }

    fn locate(&self, r: usize, v: f64) -> usize {
        let k = self.source.summary_len();
        let summary = &self.summary[r * k..(r + 1) * k];
        self.source.locate(summary, self.row_sum[r], r, v)
    }
}

/// The noise of one δ-environment: δ = σ·z for the unit draw z of (MDP, seed).
#[derive(Debug, Clone)]
pub struct DeltaEnv {
    sigma: Sigma,
    unit: Arc<UnitNoise>,
}

impl DeltaEnv {
    /// Draws the δ-environment of `mdp` for `(sigma, seed)`. Cost: one normal variate per
    /// (row, state).
    pub fn new(mdp: &Mdp, sigma: Sigma, seed: u64) -> DeltaEnv {
        DeltaEnv::scaled(Arc::new(UnitNoise::new(mdp, seed)), sigma)
    }

    /// [`DeltaEnv::new`] with the noise values made positive by `sign` (`Sign::Clipped` for
    /// `signed-noise`).
    pub fn with_sign(mdp: &Mdp, sigma: Sigma, seed: u64, sign: Sign) -> DeltaEnv {
        DeltaEnv::scaled(
            Arc::new(UnitNoise::with_sign(mdp, seed, sign, Generator::Blocks)),
            sigma,
        )
    }

    /// The δ-environment σ·z of an existing unit draw (no new variates).
    pub fn scaled(unit: Arc<UnitNoise>, sigma: Sigma) -> DeltaEnv {
        DeltaEnv { sigma, unit }
    }

    pub fn sigma(&self) -> Sigma {
        self.sigma
    }

    pub fn seed(&self) -> u64 {
        self.unit.seed
    }

    pub fn generator(&self) -> Generator {
        self.unit.generator()
    }

    /// Σ_j |δ(r, j)|.
    pub fn row_noise(&self, r: usize) -> f64 {
        self.sigma.get() * self.unit.row_sum[r]
    }

    pub fn sign(&self) -> Sign {
        self.unit.sign()
    }

    /// All noise values of a row, j = 0 .. n: |δ(r, j)|, or max(δ(r, j), 0) for clipped
    /// noise (for brute-force checks and dynamic programming).
    pub fn abs_delta_row(&self, r: usize, out: &mut Vec<f64>) {
        self.unit.source.row(self.sigma.get(), r, out);
    }

    /// The unit draw's values x of a row (δ = σ·x), j = 0 .. n: what every σ of this draw
    /// shares (dynamic programming over several σ reads them once).
    pub fn unit_row(&self, r: usize, out: &mut Vec<f64>) {
        self.unit.source.row(1.0, r, out);
    }

    /// Whether `other` is σ'·x of the same unit draw x.
    pub fn shares_draw(&self, other: &DeltaEnv) -> bool {
        Arc::ptr_eq(&self.unit, &other.unit)
    }

    /// The whole distribution T_δ(.|r) as a dense vector (brute force, for tests).
    pub fn dense_row(&self, mdp: &Mdp, r: usize) -> Vec<f64> {
        let mut row = Vec::new();
        self.abs_delta_row(r, &mut row);
        normalise_dense(mdp, r, row)
    }

    /// Samples the next state of row `r` from T_δ exactly: u uniform on [0, n + σΣ|z|);
    /// below n a standard successor by p, above it the state whose |z| interval holds
    /// (u - n)/σ.
    #[inline]
    pub fn sample(&self, mdp: &Mdp, r: usize, rng: &mut seed::Rng) -> usize {
        self.land(mdp, r, rng).state(mdp)
    }

    /// [`DeltaEnv::sample`], saying whether a standard successor (which entry) or the noise
    /// (which state) was drawn.
    #[inline(always)]
    fn land(&self, mdp: &Mdp, r: usize, rng: &mut seed::Rng) -> Landing {
        self.land_at(mdp, r, rng.random::<f64>())
    }

    /// [`DeltaEnv::land`] for the uniform `x` in [0, 1) the step draws (its only draw).
    #[inline(always)]
    fn land_at(&self, mdp: &Mdp, r: usize, x: f64) -> Landing {
        self.land_scaled(mdp, r, self.scaled_uniform(r, x))
    }

    /// u = x·(n + Σ_j |δ(r, j)|): where the uniform `x` of a step from row `r` falls on the
    /// row's whole mass (below n on a standard successor, above it on the noise). The
    /// lockstep lanes compute it for all lanes before [`World::play_scaled`], so that the
    /// rows' sums are loaded together rather than one after another's branch.
    #[inline(always)]
    pub fn scaled_uniform(&self, r: usize, x: f64) -> f64 {
        x * (self.unit.source.n_states() as f64 + self.row_noise(r))
    }

    /// For u = [`DeltaEnv::scaled_uniform`]: when u falls on a standard successor (u < n),
    /// the uniform x = u / n in [0, 1) by which [`sample_standard`] picks it; `None` when
    /// it falls on the noise.
    #[inline(always)]
    pub fn standard_uniform(&self, u: f64) -> Option<f64> {
        let n = self.unit.source.n_states() as f64;
        if u < n { Some(u / n) } else { None }
    }

    /// [`DeltaEnv::land_at`] from u = [`DeltaEnv::scaled_uniform`].
    #[inline(always)]
    fn land_scaled(&self, mdp: &Mdp, r: usize, u: f64) -> Landing {
        if let Some(x) = self.standard_uniform(u) {
            return Landing::Entry(standard_entry(mdp, r, x));
        }
        let n = self.unit.source.n_states() as f64;
        Landing::Noise(
            self.unit
                .locate(r, ((u - n) / self.sigma.get()).min(self.unit.row_sum[r])),
        )
    }
}

/// Where a noisy sample landed: on a standard successor, as an entry of the row (whose
/// reward the table holds), or on a state the noise drew.
#[derive(Debug, Clone, Copy)]
enum Landing {
    Entry(usize),
    Noise(usize),
}

impl Landing {
    #[inline]
    fn state(self, mdp: &Mdp) -> usize {
        match self {
            Landing::Entry(e) => mdp.next[e] as usize,
            Landing::Noise(s) => s,
        }
    }
}

/// (n·p + noise) / (n + Σ noise) from a row's noise values.
fn normalise_dense(mdp: &Mdp, r: usize, mut row: Vec<f64>) -> Vec<f64> {
    let n = row.len() as f64;
    let total: f64 = row.iter().sum();
    for e in mdp.entries(r) {
        row[mdp.next[e] as usize] += n * mdp.prob[e];
    }
    let z = n + total;
    row.iter_mut().for_each(|x| *x /= z);
    row
}

/// Which episode a per-episode δ draw belongs to (`noise-per-episode`, SPEC 8.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Train = 0,
    Test = 1,
}

/// A fresh δ draw for every episode (`noise-per-episode`, SPEC 8.8), exact and lazy.
///
/// The draw of an episode is the unit draw of the key (MDP identity, noise seed, phase,
/// episode index): a pure function of those, so two agents of seed k on the same target
/// face the same draw in the same episode. Rebuilding a whole [`UnitNoise`] per episode would
/// cost one normal variate per (row, state) of the MDP (816 × 466 = 380 k on v3, 2.3 M on
/// Pong p2) for an episode of a few hundred steps. Instead the row sums and block sums of a
/// row are computed the first time the episode takes that row, and stamped with the
/// episode: the cost is one variate per state for each *distinct* row an episode takes
/// (plus, as for the fixed draw, half a block per noisy sample). That is the least an exact
/// sampler can do: the normaliser n + Σ_j |δ(r, j)| of a row needs every one of its values.
/// Memory: the same per-row sums as a [`UnitNoise`], reused across episodes.
#[derive(Debug)]
pub struct EpisodeNoise {
    sigma: Sigma,
    pub seed: u64,
    mdp_identity: u64,
    sign: Sign,
    n_rows: usize,
    rows: std::cell::RefCell<EpisodeRows>,
}

#[derive(Debug)]
struct EpisodeRows {
    source: Source,
    /// The current episode; a row is valid for it when `stamp[r] == epoch`.
    epoch: u32,
    stamp: Vec<u32>,
    row_sum: Vec<f64>,
    summary: Vec<f64>,
}

impl EpisodeNoise {
    /// The per-episode noise of `mdp` at `sigma` for noise seed `seed`, drawn by
    /// `generator`. No variate is drawn until [`EpisodeNoise::begin`] names an episode and
    /// a row is taken.
    pub fn new(
        mdp: &Mdp,
        sigma: Sigma,
        sign: Sign,
        seed: u64,
        generator: Generator,
    ) -> EpisodeNoise {
        let source = Source::new(generator, 0, mdp.n_states(), sign);
        EpisodeNoise {
            sigma,
            seed,
            mdp_identity: mdp.identity,
            sign,
            n_rows: mdp.n_rows(),
            rows: std::cell::RefCell::new(EpisodeRows {
                source,
                epoch: 0,
                stamp: vec![0; mdp.n_rows()],
                row_sum: vec![0.0; mdp.n_rows()],
                summary: vec![0.0; mdp.n_rows() * source.summary_len()],
            }),
        }
    }

    pub fn sigma(&self) -> Sigma {
        self.sigma
    }

    /// The key of the draw of one episode.
    pub fn episode_key(&self, phase: Phase, index: u64) -> u64 {
        seed::derive(&[
            stream::NOISE,
            self.mdp_identity,
            self.seed,
            stream::EPISODE,
            phase as u64,
            index,
        ])
    }

    /// Starts an episode: from now on the draw is that of (phase, index).
    pub fn begin(&self, phase: Phase, index: u64) {
        let mut rows = self.rows.borrow_mut();
        let key = self.episode_key(phase, index);
        rows.source.rekey(key);
        rows.epoch = rows.epoch.wrapping_add(1);
        if rows.epoch == 0 {
            // After 2^32 episodes a stale stamp could look current: start over.
            rows.stamp.iter_mut().for_each(|s| *s = 0);
            rows.epoch = 1;
        }
    }

    /// The noise values of row r in the current episode (brute force, for tests).
    pub fn noise_row(&self, r: usize, out: &mut Vec<f64>) {
        self.rows.borrow().source.row(self.sigma.get(), r, out);
    }

    /// T_δ(.|r) of the current episode as a dense vector (brute force, for tests).
    pub fn dense_row(&self, mdp: &Mdp, r: usize) -> Vec<f64> {
        let mut row = Vec::new();
        self.noise_row(r, &mut row);
        normalise_dense(mdp, r, row)
    }

    /// Samples the next state of row `r` from the current episode's T_δ exactly, as
    /// [`DeltaEnv::sample`] does.
    #[inline]
    pub fn sample(&self, mdp: &Mdp, r: usize, rng: &mut seed::Rng) -> usize {
        self.land(mdp, r, rng).state(mdp)
    }

    /// [`EpisodeNoise::sample`], saying where the sample landed.
    fn land(&self, mdp: &Mdp, r: usize, rng: &mut seed::Rng) -> Landing {
        self.land_at(mdp, r, rng.random::<f64>())
    }

    /// [`EpisodeNoise::land`] for the uniform `x` in [0, 1) the step draws (its only draw:
    /// a row's sums are regenerated from their own counter-based seeds).
    fn land_at(&self, mdp: &Mdp, r: usize, x: f64) -> Landing {
        debug_assert!(r < self.n_rows);
        let mut guard = self.rows.borrow_mut();
        let rows = &mut *guard;
        assert!(
            rows.epoch > 0,
            "EpisodeNoise::begin names the episode first"
        );
        let k = rows.source.summary_len();
        if rows.stamp[r] != rows.epoch {
            let source = rows.source;
            source.summarise(
                r,
                &mut rows.row_sum[r..r + 1],
                &mut rows.summary[r * k..(r + 1) * k],
            );
            rows.stamp[r] = rows.epoch;
        }
        let n = rows.source.n_states() as f64;
        let u = x * (n + self.sigma.get() * rows.row_sum[r]);
        if u < n {
            return Landing::Entry(standard_entry(mdp, r, u / n));
        }
        let summary = &rows.summary[r * k..(r + 1) * k];
        Landing::Noise(rows.source.locate(
            summary,
            rows.row_sum[r],
            r,
            ((u - n) / self.sigma.get()).min(rows.row_sum[r]),
        ))
    }

    pub fn sign(&self) -> Sign {
        self.sign
    }
}

/// Picks a standard successor of row `r` for a uniform `x` in [0, 1).
#[inline]
pub fn sample_standard(mdp: &Mdp, r: usize, x: f64) -> usize {
    mdp.next[standard_entry(mdp, r, x)] as usize
}

/// The entry of row `r` that a uniform `x` in [0, 1) picks by the probabilities (the last
/// one if rounding leaves `x` past them all).
#[inline]
fn standard_entry(mdp: &Mdp, r: usize, mut x: f64) -> usize {
    let entries = mdp.entries(r);
    let last = entries.end - 1;
    for e in entries {
        if x < mdp.prob[e] || e == last {
            return e;
        }
        x -= mdp.prob[e];
    }
    unreachable!("a live row has at least one successor")
}

/// Where a noisy world's δ comes from.
#[derive(Debug, Clone, Copy)]
pub enum Draw<'a> {
    /// One draw for all episodes (SPEC 4).
    Fixed(&'a DeltaEnv),
    /// A fresh draw for every episode (SPEC 8.8).
    PerEpisode(&'a EpisodeNoise),
}

/// The noise of a world: the δ draw, and how a noisy jump plays.
#[derive(Debug, Clone, Copy)]
pub struct Noise<'a> {
    pub draw: Draw<'a>,
    /// `Some` for PacMan under `jump` (SPEC 8.1); else the game moves to s' as a whole.
    pub jump: Option<&'a PacmanJump>,
}

impl<'a> Noise<'a> {
    /// One draw for every episode; jumps move to s' as a whole (the default).
    pub fn fixed(env: &'a DeltaEnv) -> Noise<'a> {
        Noise {
            draw: Draw::Fixed(env),
            jump: None,
        }
    }
}

/// A training or test world: an MDP and, if noisy, its δ draw.
#[derive(Debug, Clone, Copy)]
pub struct World<'a> {
    pub mdp: &'a Mdp,
    pub noise: Option<Noise<'a>>,
}

impl<'a> World<'a> {
    /// One step from row `r` of state `s`: (next state, reward, whether the episode ends).
    /// The episode ends when the next state is terminal, except under `jump`, where a jump
    /// can end it in a state the table has as live (SPEC 8.1, [`PacmanJump::play`]).
    ///
    /// The default worlds (noise-free, or one fixed δ draw played as a teleport) are played
    /// here, inlined into the learners' loops; the variants' worlds out of line, so that
    /// their machinery costs the default nothing.
    #[inline(always)]
    pub fn play(&self, s: usize, r: usize, rng: &mut seed::Rng) -> (usize, f64, bool) {
        self.play_at(s, r, rng.random::<f64>())
    }

    /// [`World::play`] for the uniform `x` in [0, 1) a step draws (every kind of world draws
    /// exactly one): for learners with generators of their own (the lockstep engine).
    #[inline(always)]
    pub fn play_at(&self, s: usize, r: usize, x: f64) -> (usize, f64, bool) {
        let landing = match self.noise {
            None => Landing::Entry(standard_entry(self.mdp, r, x)),
            Some(Noise {
                draw: Draw::Fixed(env),
                jump: None,
            }) => env.land_at(self.mdp, r, x),
            Some(noise) => return self.play_variant(noise, s, r, x),
        };
        self.arrive(s, landing)
    }

    /// The δ draw of a world whose steps are that draw's (one draw for every episode, no
    /// jump): what [`World::play_scaled`] plays.
    #[inline(always)]
    pub fn fixed_draw(&self) -> Option<&'a DeltaEnv> {
        match self.noise {
            Some(Noise {
                draw: Draw::Fixed(env),
                jump: None,
            }) => Some(env),
            _ => None,
        }
    }

    /// [`World::play_at`] of a world with the fixed draw `env` ([`World::fixed_draw`]), for
    /// u = `env.scaled_uniform(r, x)`: the same step, in two halves.
    #[inline(always)]
    pub fn play_scaled(&self, env: &DeltaEnv, s: usize, r: usize, u: f64) -> (usize, f64, bool) {
        self.arrive(s, env.land_scaled(self.mdp, r, u))
    }

    /// (next state, reward, whether it is terminal) of a step from `s` that landed so; a
    /// standard successor's reward is read from the table (built as r(s, s') for the row's
    /// state s, which `s` is).
    #[inline(always)]
    fn arrive(&self, s: usize, landing: Landing) -> (usize, f64, bool) {
        let mdp = self.mdp;
        let (next, reward) = match landing {
            Landing::Entry(e) => (mdp.next[e] as usize, mdp.reward[e]),
            Landing::Noise(next) => (next, mdp.reward_of(s, next)),
        };
        (next, reward, mdp.kind[next].is_terminal())
    }

    /// [`World::play`] under the noise variants: a fresh draw per episode, or the jump rules.
    #[inline(never)]
    fn play_variant(&self, noise: Noise, s: usize, r: usize, x: f64) -> (usize, f64, bool) {
        let landing = match noise.draw {
            Draw::Fixed(env) => env.land_at(self.mdp, r, x),
            Draw::PerEpisode(env) => env.land_at(self.mdp, r, x),
        };
        match noise.jump {
            Some(jump) => jump.play(self.mdp, s, landing.state(self.mdp)),
            None => self.arrive(s, landing),
        }
    }

    /// One step from row `r`: the next state and its reward r(s, s') ([`World::play`]
    /// without the end flag).
    #[inline]
    pub fn step(&self, s: usize, r: usize, rng: &mut seed::Rng) -> (usize, f64) {
        let (next, reward, _) = self.play(s, r, rng);
        (next, reward)
    }
}

/// The exact expected share of a row's probability that the noise puts outside the row's k
/// standard successors, for n states and noise level σ:
/// E[A / (n + A + B)] with A the sum of n-k and B of k half-normal |δ|. Computed from
/// 1/c = ∫₀^∞ e^{-ct} dt, which factorises over the independent |δ|:
/// E = (n-k) ∫₀^∞ e^{-nt} M'(t) M(t)^{n-1} dt, with M(t) = E[e^{-t|δ|}] and
/// M'(t) = E[|δ| e^{-t|δ|}] in closed form through erfc.
pub fn expected_off_support_share(n: usize, k: usize, sigma: f64) -> f64 {
    if sigma == 0.0 {
        return 0.0;
    }
    let sqrt2 = std::f64::consts::SQRT_2;
    // For |δ| half-normal with scale σ: M(t) = exp(σ²t²/2)·erfc(σt/√2).
    let m = |t: f64| {
        let a = sigma * t / sqrt2;
        (a * a).exp() * libm::erfc(a)
    };
    let dm = |t: f64| sigma * (2.0 / std::f64::consts::PI).sqrt() - sigma * sigma * t * m(t);
    // The integrand decays like e^{-n t}; integrate in u = n t on [0, 60] (Simpson).
    let nf = n as f64;
    let steps = 20_000;
    let h = 60.0 / steps as f64;
    let f = |u: f64| {
        let t = u / nf;
        (-u).exp() * dm(t) * m(t).powi(n as i32 - 1) / nf
    };
    let mut sum = f(0.0) + f(60.0);
    for i in 1..steps {
        sum += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    (n - k) as f64 * sum * h / 3.0
}
