//! A navigation-flavoured test POMDP: a robot in a corridor of `length` cells
//! with a noisy range sensor facing the right wall, plus one state variable that
//! matters to nothing (a ceiling light that flickers) — the factor value-directed
//! compression should discard.
//!
//! * Variables: `pos ∈ 0..length`, `light ∈ {0, 1}`.
//! * Actions: 0 = left, 1 = right, 2 = stay.
//! * `pos'`: intended cell w.p. 0.8, stay 0.15, one cell the other way 0.05
//!   (clipped at the walls); stay keeps the cell. `light'` flips w.p. 0.1.
//! * Observation `z ∈ 0..length`: the range `length − 1 − pos'` w.p. 0.7, one
//!   cell off either way w.p. 0.15 each (mass beyond the ends stays on the end).
//! * Reward: `+10` in the last cell (the goal), `−0.5` per move. Discount 0.9.

use super::factored::{Cpt, FactoredPomdp, RewardTerm};

/// The factored corridor model.
pub fn corridor(length: usize) -> FactoredPomdp {
    assert!(length >= 2, "corridor length must be at least 2");
    let l = length;
    let clamp = |p: i64| p.clamp(0, l as i64 - 1) as usize;
    let pos_cpt = |action: usize| {
        let mut t = vec![0.0; l * l];
        for p in 0..l {
            let row = &mut t[p * l..(p + 1) * l];
            match action {
                2 => row[p] = 1.0,
                _ => {
                    let dir = if action == 1 { 1 } else { -1 };
                    row[clamp(p as i64 + dir)] += 0.8;
                    row[p] += 0.15;
                    row[clamp(p as i64 - dir)] += 0.05;
                }
            }
        }
        Cpt { parents: vec![0], table: t }
    };
    let light = Cpt { parents: vec![1], table: vec![0.9, 0.1, 0.1, 0.9] };
    let mut o = vec![0.0; l * l];
    for p in 0..l {
        let d = (l - 1 - p) as i64;
        let row = &mut o[p * l..(p + 1) * l];
        row[d as usize] += 0.7;
        row[clamp(d - 1)] += 0.15;
        row[clamp(d + 1)] += 0.15;
    }
    let observation = Cpt { parents: vec![0], table: o };
    let reward = |action: usize| {
        let cost = if action == 2 { 0.0 } else { -0.5 };
        vec![RewardTerm {
            parents: vec![0],
            table: (0..l).map(|p| cost + if p == l - 1 { 10.0 } else { 0.0 }).collect(),
        }]
    };
    FactoredPomdp {
        vars: vec![("pos".into(), l), ("light".into(), 2)],
        n_actions: 3,
        n_obs: l,
        transition: (0..3).map(|a| vec![pos_cpt(a), light.clone()]).collect(),
        observation: vec![observation; 3],
        reward: (0..3).map(reward).collect(),
        discount: 0.9,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flattens_to_a_valid_model_and_is_smaller_factored() {
        let f = corridor(8);
        let p = f.flatten().unwrap();
        assert_eq!((p.n_states, p.n_actions, p.n_obs), (16, 3, 8));
        // Product rule: T((pos', light') | (pos, light), right).
        let s = p.state_index(&[3, 0]);
        let t = |x: &[usize]| p.trans[1][s].iter().find(|e| e.0 == p.state_index(x)).map_or(0.0, |e| e.1);
        assert!((t(&[4, 0]) - 0.8 * 0.9).abs() < 1e-12);
        assert!((t(&[2, 1]) - 0.05 * 0.1).abs() < 1e-12);
        assert_eq!(t(&[6, 0]), 0.0);
        assert_eq!(p.state_values(s), vec![3, 0]);
        let (fac, flat) = f.parameter_count();
        assert!(fac < flat / 2, "{fac} vs {flat}");
        // A broken CPT is named.
        let mut bad = f.clone();
        bad.transition[0][1].table[0] = 0.5;
        assert!(bad.flatten().unwrap_err().to_string().contains("transition[0][light]"));
    }
}
