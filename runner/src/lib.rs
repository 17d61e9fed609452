//! The job runner: the one function that runs a sweep job, whatever its agents. A job's
//! tabular runs go to the core's engine (`indoor_core::run::run_tabular_job`), its DQN runs to
//! the DQN's (`indoor_dqn::run_dqn_job`), and the results come back in the job's order. The
//! worker, `indoor train`, the time estimate, the sweep bench and the Python package all call
//! [`run_job`], so that every entry point runs every agent the same way.

use indoor_core::agents::Algorithm;
use indoor_core::run::{RunError, RunResult, RunSpec, run_tabular_job};
use indoor_dqn::{DqnError, run_dqn_job};

/// Why a job could not run.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Tabular(#[from] RunError),
    #[error(transparent)]
    Dqn(#[from] DqnError),
}

/// Runs a job of any agent types; results in the job's order. `Ok(None)` when
/// `should_stop` said stop (it is polled between tabular runs and every few DQN ticks).
pub fn run_job(
    runs: &[RunSpec],
    should_stop: &dyn Fn() -> bool,
) -> Result<Option<Vec<RunResult>>, JobError> {
    let is_dqn = |r: &RunSpec| matches!(r.agent.algorithm, Algorithm::Dqn(_));
    let (dqn, tabular): (Vec<usize>, Vec<usize>) = (0..runs.len()).partition(|&i| is_dqn(&runs[i]));
    if dqn.is_empty() {
        return Ok(run_tabular_job(runs, should_stop)?);
    }
    if tabular.is_empty() {
        return Ok(run_dqn_job(runs, should_stop)?);
    }
    let pick = |idx: &[usize]| -> Vec<RunSpec> { idx.iter().map(|&i| runs[i].clone()).collect() };
    let Some(tabular_results) = run_tabular_job(&pick(&tabular), should_stop)? else {
        return Ok(None);
    };
    let Some(dqn_results) = run_dqn_job(&pick(&dqn), should_stop)? else {
        return Ok(None);
    };
    let mut out: Vec<Option<RunResult>> = vec![None; runs.len()];
    for (i, r) in tabular.into_iter().zip(tabular_results) {
        out[i] = Some(r);
    }
    for (i, r) in dqn.into_iter().zip(dqn_results) {
        out[i] = Some(r);
    }
    Ok(Some(
        out.into_iter()
            .map(|r| r.expect("every run was run"))
            .collect(),
    ))
}
