//! `orchestrator experiment pomdp`: POMDP belief-space reduction (docs/paper.md §4, the
//! paper's §3.1.1) on the corridor model — factored representation, zero-probability
//! pruning (eqs. 14–17), lossless value-directed compression and VDC-NMF against the
//! eq. 18 error bound (`roam_plan::pomdp::study`). Writes `pomdp.csv` (one row per
//! compression), `episode.csv` (pruning per step), `pomdp.svg` and `summary.json`.

use crate::plot::{PlotOptions, Series, line_plot};
use anyhow::{Context, Result};
use roam_plan::pomdp::study::{Study, StudyConfig, run_study};
use std::path::PathBuf;

#[derive(Debug, Clone)]
pub struct PomdpExperiment {
    pub study: StudyConfig,
    pub out: PathBuf,
}

pub fn run(e: &PomdpExperiment) -> Result<Study> {
    let s = run_study(&e.study).map_err(|x| anyhow::anyhow!("experiment pomdp: {x}"))?;
    std::fs::create_dir_all(&e.out).with_context(|| format!("creating {}", e.out.display()))?;
    let w = |n: &str, t: &str| super::write_file(&e.out.join(n), t);
    w("pomdp.csv", &rows_csv(&s))?;
    w("episode.csv", &episode_csv(&s))?;
    // Value error and its eq. 18 bound against the compressed dimension (VDC-NMF
    // rows that were built), both over the plans' value range.
    let nmf: Vec<_> = s.rows.iter().filter(|r| r.method == "vdc-nmf" && r.error.is_none()).collect();
    let series = [
        Series::new(
            "value error |b·α − b̃·α̃|",
            nmf.iter().map(|r| (r.dim as f64, r.value_error_rel)).collect(),
        ),
        Series::new(
            "eq. 18 bound",
            nmf.iter().map(|r| (r.dim as f64, r.bound / r.value_range.max(1e-12))).collect(),
        ),
    ];
    let title = format!(
        "VDC-NMF, corridor of {} states (lossless dim {}), depth-{} plans",
        s.n_states, s.rows[0].dim, e.study.plan_depth
    );
    w(
        "pomdp.svg",
        &line_plot(&series, &PlotOptions::new(&title, "compressed dimension l", "error / value range")),
    )?;
    w("summary.json", &serde_json::to_string_pretty(&s)?)?;
    Ok(s)
}

/// `pomdp.csv`: one row per compression.
fn rows_csv(s: &Study) -> String {
    let mut csv = String::from(
        "method,rank,dim,eps,bound,value_error,value_range,value_error_rel,bound_violations,tracked_steps,pz_error,\
         reward_error_rel,update_madds,error\n",
    );
    for r in &s.rows {
        csv += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.method,
            r.rank.map_or(String::new(), |k| k.to_string()),
            r.dim,
            r.eps,
            r.bound,
            r.value_error,
            r.value_range,
            r.value_error_rel,
            r.bound_violations,
            r.tracked_steps,
            r.pz_error,
            r.reward_error_rel,
            r.update_madds,
            r.error.as_deref().unwrap_or("").replace(',', ";"),
        );
    }
    csv
}

/// `episode.csv`: the pruning at each step of the simulated episode.
fn episode_csv(s: &Study) -> String {
    let mut ep =
        String::from("t,action,observation,omega,omega_next,madds_plain,madds_pruned,belief_difference\n");
    for x in &s.episode {
        ep += &format!(
            "{},{},{},{},{},{},{},{}\n",
            x.t,
            x.action,
            x.observation,
            x.omega,
            x.omega_next,
            x.madds_plain,
            x.madds_pruned,
            x.belief_difference
        );
    }
    ep
}

/// The human-readable summary `experiment pomdp` prints.
pub fn format_summary(s: &Study) -> String {
    let mut o = format!(
        "corridor POMDP: {} states, {} actions, {} observations\n\
         factored model: {} numbers, flat: {} ({:.1}x fewer)\n\
         pruning over {} steps: mean |ω(b)| {:.1} of {}, pruned update {:.1} % of the plain work, \
         largest belief difference {:.1e}\n\n",
        s.n_states,
        s.n_actions,
        s.n_obs,
        s.factored_parameters,
        s.flat_parameters,
        s.flat_parameters as f64 / s.factored_parameters.max(1) as f64,
        s.episode.len(),
        s.mean_omega(),
        s.n_states,
        100.0 * s.pruned_work_share(),
        s.max_belief_difference(),
    );
    o +=
        "method    rank  dim  value err (of range)  eq.18 bound  violations  tracked  P(z) err  reward err\n";
    for r in &s.rows {
        if let Some(e) = &r.error {
            o += &format!(
                "{:<8}  {:>4}  —    not built: {e}\n",
                r.method,
                r.rank.map_or("—".into(), |k| k.to_string())
            );
            continue;
        }
        o += &format!(
            "{:<8}  {:>4}  {:>3}  {:>9.2e} ({:>6.2} %)  {:>11.2e}  {:>10}  {:>4}/{:<3}  {:>8.1e}  {:>9.2} %\n",
            r.method,
            r.rank.map_or("—".into(), |k| k.to_string()),
            r.dim,
            r.value_error,
            100.0 * r.value_error_rel,
            r.bound,
            r.bound_violations,
            r.tracked_steps,
            s.episode.len(),
            r.pz_error,
            100.0 * r.reward_error_rel,
        );
    }
    o
}
