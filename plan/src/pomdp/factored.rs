//! The decomposable (factored) POMDP of paper §3.1.1: the state is a set of
//! variables `X = {X₁ … X_n}`, and a dynamic Bayesian network gives each next-state
//! variable a conditional probability table over its parents among the current
//! variables (per action). The joint transition is the product
//! `T(s'|s,a) = Π_i P(X_i' = x_i' | parents(X_i'), a)`; the observation has one
//! CPT over next-state variables; the reward is a sum of terms over few variables.
//!
//! The point of the representation is size: with `n` Boolean variables and at
//! most `k` parents each, a flat transition table has `|A|·2^{2n}` entries, the
//! DBN `|A|·n·2^{k+1}` ([`FactoredPomdp::parameter_count`]).

use super::Pomdp;
use crate::dense::Matrix;
use crate::error::PlanError;

/// A conditional probability table `P(child | parents)`:
/// `table[config · child_size + value]`, where `config` is the mixed-radix index
/// of the parents' values (first parent fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct Cpt {
    pub parents: Vec<usize>,
    pub table: Vec<f64>,
}

/// An additive reward term `R_j(parents, a)`: `table[config]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RewardTerm {
    pub parents: Vec<usize>,
    pub table: Vec<f64>,
}

/// A factored POMDP.
#[derive(Debug, Clone, PartialEq)]
pub struct FactoredPomdp {
    /// Variable names and sizes.
    pub vars: Vec<(String, usize)>,
    pub n_actions: usize,
    pub n_obs: usize,
    /// `transition[a][i]`: CPT of next-state variable `i` over current variables.
    pub transition: Vec<Vec<Cpt>>,
    /// `observation[a]`: CPT of the observation over next-state variables.
    pub observation: Vec<Cpt>,
    /// `reward[a]`: additive terms over current variables.
    pub reward: Vec<Vec<RewardTerm>>,
    pub discount: f64,
}

fn config(parents: &[usize], x: &[usize], dims: &[usize]) -> usize {
    parents.iter().rev().fold(0, |acc, &p| acc * dims[p] + x[p])
}

fn configs(parents: &[usize], dims: &[usize]) -> usize {
    parents.iter().map(|&p| dims[p]).product()
}

impl FactoredPomdp {
    pub fn dims(&self) -> Vec<usize> {
        self.vars.iter().map(|v| v.1).collect()
    }

    /// Checks table sizes and that each CPT row is a distribution.
    pub fn validate(&self) -> Result<(), PlanError> {
        let dims = self.dims();
        let row_check = |cpt: &Cpt, size: usize, what: &str| -> Result<(), PlanError> {
            if let Some(p) = cpt.parents.iter().find(|&&p| p >= dims.len()) {
                return Err(PlanError::config(&format!("{what}.parents"), p, &format!("< {}", dims.len())));
            }
            let want = configs(&cpt.parents, &dims) * size;
            if cpt.table.len() != want {
                return Err(PlanError::shape(&format!("{what} table"), want, cpt.table.len()));
            }
            for (c, row) in cpt.table.chunks(size).enumerate() {
                let sum: f64 = row.iter().sum();
                if row.iter().any(|p| super::bad_prob(*p)) || (sum - 1.0).abs() > 1e-9 {
                    return Err(PlanError::Distribution(format!(
                        "{what}: parent configuration {c} sums to {sum}"
                    )));
                }
            }
            Ok(())
        };
        for a in 0..self.n_actions {
            if self.transition[a].len() != dims.len() {
                return Err(PlanError::shape("CPTs per action", dims.len(), self.transition[a].len()));
            }
            for (i, cpt) in self.transition[a].iter().enumerate() {
                row_check(cpt, dims[i], &format!("transition[{a}][{}]", self.vars[i].0))?;
            }
            row_check(&self.observation[a], self.n_obs, &format!("observation[{a}]"))?;
            for (j, t) in self.reward[a].iter().enumerate() {
                let want = configs(&t.parents, &dims);
                if t.table.len() != want {
                    return Err(PlanError::shape(&format!("reward[{a}][{j}] table"), want, t.table.len()));
                }
            }
        }
        Ok(())
    }

    /// Numbers stored: factored (the CPTs and reward terms) and flat
    /// (`|A|·(|S|² + |S|·|Z| + |S|)`).
    pub fn parameter_count(&self) -> (usize, usize) {
        let n: usize = self.dims().iter().product();
        let factored = (0..self.n_actions)
            .map(|a| {
                self.transition[a].iter().map(|c| c.table.len()).sum::<usize>()
                    + self.observation[a].table.len()
                    + self.reward[a].iter().map(|t| t.table.len()).sum::<usize>()
            })
            .sum();
        (factored, self.n_actions * (n * n + n * self.n_obs + n))
    }

    /// The flat model (product rule over the DBN).
    pub fn flatten(&self) -> Result<Pomdp, PlanError> {
        self.validate()?;
        let dims = self.dims();
        let n: usize = dims.iter().product();
        let mut flat = Pomdp {
            dims: dims.clone(),
            n_states: n,
            n_actions: self.n_actions,
            n_obs: self.n_obs,
            trans: vec![vec![Vec::new(); n]; self.n_actions],
            obs: vec![Matrix::zeros(n, self.n_obs); self.n_actions],
            reward: vec![vec![0.0; n]; self.n_actions],
            discount: self.discount,
        };
        let values: Vec<Vec<usize>> = (0..n).map(|s| flat.state_values(s)).collect();
        for a in 0..self.n_actions {
            for s in 0..n {
                let x = &values[s];
                for (s2, x2) in values.iter().enumerate() {
                    let p: f64 = self.transition[a]
                        .iter()
                        .enumerate()
                        .map(|(i, cpt)| cpt.table[config(&cpt.parents, x, &dims) * dims[i] + x2[i]])
                        .product();
                    if p > 0.0 {
                        flat.trans[a][s].push((s2, p));
                    }
                }
                let o = &self.observation[a];
                let c = config(&o.parents, x, &dims);
                for z in 0..self.n_obs {
                    flat.obs[a][(s, z)] = o.table[c * self.n_obs + z];
                }
                flat.reward[a][s] =
                    self.reward[a].iter().map(|t| t.table[config(&t.parents, x, &dims)]).sum();
            }
        }
        flat.validate()?;
        Ok(flat)
    }
}
