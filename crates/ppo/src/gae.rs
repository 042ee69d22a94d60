//! Generalised advantage estimation (Schulman et al. 2016).
//!
//! Storage is time-major: entry `t·N + e` is env `e` at step `t`. `dones[t·N+e]` says the episode
//! ended at that step (terminated or truncated); the observation that follows is a fresh episode's,
//! so nothing flows across it. Truncation is bootstrapped by the caller, which adds
//! `γ·V(final_obs)` to that step's reward before calling this (so a time limit is not treated as a
//! true terminal).
//!
//! δ_t = r_t + γ·V_{t+1}·(1 − done_t) − V_t,  A_t = δ_t + γ·λ·(1 − done_t)·A_{t+1},  R_t = A_t + V_t,
//! with V_T the value of the observation after the last step (`last_values`).

/// Fills `advantages` and `returns` (both T·N).
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
pub fn compute_gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    last_values: &[f32],
    num_envs: usize,
    gamma: f64,
    lambda: f64,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    let total = rewards.len();
    assert!(num_envs > 0 && total.is_multiple_of(num_envs), "GAE: length not a multiple of num_envs");
    assert!(values.len() == total && dones.len() == total && advantages.len() == total && returns.len() == total);
    let steps = total / num_envs;
    for e in 0..num_envs {
        let mut next_value = last_values[e] as f64;
        let mut next_adv = 0.0f64;
        for t in (0..steps).rev() {
            let i = t * num_envs + e;
            let live = if dones[i] { 0.0 } else { 1.0 };
            let v = values[i] as f64;
            let delta = rewards[i] as f64 + gamma * next_value * live - v;
            next_adv = delta + gamma * lambda * live * next_adv;
            advantages[i] = next_adv as f32;
            returns[i] = (next_adv + v) as f32;
            next_value = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_hand_computation() {
        // One env, 3 steps, episode ends at t = 1; γ = 0.5, λ = 0.5.
        // t=2: δ = 1 + 0.5·4 − 3 = 0           A = 0
        // t=1: done: δ = 2 − 2 = 0             A = 0
        // t=0: δ = 1 + 0.5·2 − 1 = 1           A = 1 + 0.25·0 = 1
        // Second env, no done: V=0, r=1, V_T=0: δ=1 each; A2=1, A1=1+0.25=1.25, A0=1+0.25·1.25=1.3125
        let r = [1.0, 1.0, 2.0, 1.0, 1.0, 1.0];
        let v = [1.0, 0.0, 2.0, 0.0, 3.0, 0.0];
        let d = [false, false, true, false, false, false];
        let last = [4.0, 0.0];
        let mut a = [0.0; 6];
        let mut ret = [0.0; 6];
        compute_gae(&r, &v, &d, &last, 2, 0.5, 0.5, &mut a, &mut ret);
        assert_eq!(a, [1.0, 1.3125, 0.0, 1.25, 0.0, 1.0]);
        assert_eq!(ret, [2.0, 1.3125, 2.0, 1.25, 3.0, 1.0]);
    }

    #[test]
    fn lambda_one_gives_discounted_returns() {
        let r = [1.0, 2.0, 3.0];
        let v = [0.5, -1.0, 2.0];
        let d = [false; 3];
        let mut a = [0.0; 3];
        let mut ret = [0.0; 3];
        compute_gae(&r, &v, &d, &[10.0], 1, 0.9, 1.0, &mut a, &mut ret);
        let want0 = 1.0 + 0.9 * 2.0 + 0.81 * 3.0 + 0.729 * 10.0;
        assert!((ret[0] as f64 - want0).abs() < 1e-5, "{}", ret[0]);
    }
}
