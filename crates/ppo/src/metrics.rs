//! The result of one training iteration, as named fields, and its `metrics.csv` columns.

/// Fixed leading columns of `metrics.csv` (environment metrics follow, in the order it reports
/// them); [`IterationRecord::columns`] gives the values in this order.
pub const METRIC_COLUMNS: [&str; 17] = [
    "iteration",
    "env_steps",
    "wall_time_s",
    "sps",
    "episodes",
    "ep_return_mean",
    "ep_length_mean",
    "policy_loss",
    "value_loss",
    "entropy",
    "approx_kl",
    "clip_fraction",
    "explained_variance",
    "learning_rate",
    "grad_norm",
    "epochs_done",
    "update_time_s",
];

/// The metrics of one iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationRecord {
    /// Iterations completed, this one included (count).
    pub iteration: u64,
    /// Environment steps of the run after this iteration (all envs together).
    pub env_steps: u64,
    /// Training time of the run so far, summed over its iterations (s).
    pub wall_time_s: f64,
    /// Environment steps per second of this iteration (rollout and update).
    pub sps: f64,
    /// Episodes that ended in this iteration's rollout (count).
    pub episodes: u64,
    /// Mean return of those episodes (NaN if none).
    pub ep_return_mean: f64,
    /// Mean length of those episodes (steps; NaN if none).
    pub ep_length_mean: f64,
    /// Mean clipped-surrogate loss over the minibatch steps.
    pub policy_loss: f64,
    /// Mean value loss mean((V − R)²) over the minibatch steps.
    pub value_loss: f64,
    /// Mean policy entropy (nats).
    pub entropy: f64,
    /// Mean approximate KL divergence to the rollout policy (nats).
    pub approx_kl: f64,
    /// Mean fraction of samples whose probability ratio was clipped.
    pub clip_fraction: f64,
    /// 1 − Var(R − V)/Var(R) of the rollout's values (see [`crate::algorithm::explained_variance`]).
    pub explained_variance: f64,
    /// Adam learning rate of this iteration's update (per unit gradient).
    pub learning_rate: f64,
    /// Mean global gradient norm before clipping.
    pub grad_norm: f64,
    /// Epochs completed (fewer than `ppo.epochs` after a KL early stop).
    pub epochs_done: u64,
    /// Time of the minibatch update (s).
    pub update_time_s: f64,
    /// The environment's metrics (name, value), in the order it reports them.
    pub env_metrics: Vec<(String, f64)>,
}

impl IterationRecord {
    /// The fixed columns as (name, value) pairs, in [`METRIC_COLUMNS`] order.
    pub fn columns(&self) -> [(&'static str, f64); 17] {
        [
            ("iteration", self.iteration as f64),
            ("env_steps", self.env_steps as f64),
            ("wall_time_s", self.wall_time_s),
            ("sps", self.sps),
            ("episodes", self.episodes as f64),
            ("ep_return_mean", self.ep_return_mean),
            ("ep_length_mean", self.ep_length_mean),
            ("policy_loss", self.policy_loss),
            ("value_loss", self.value_loss),
            ("entropy", self.entropy),
            ("approx_kl", self.approx_kl),
            ("clip_fraction", self.clip_fraction),
            ("explained_variance", self.explained_variance),
            ("learning_rate", self.learning_rate),
            ("grad_norm", self.grad_norm),
            ("epochs_done", self.epochs_done as f64),
            ("update_time_s", self.update_time_s),
        ]
    }

    /// The value of a fixed column or an environment metric, by name.
    pub fn get(&self, column: &str) -> Option<f64> {
        self.columns()
            .iter()
            .find(|(c, _)| *c == column)
            .map(|(_, v)| *v)
            .or_else(|| self.env_metrics.iter().find(|(n, _)| n == column).map(|(_, v)| *v))
    }

    /// The `metrics.csv` header: [`METRIC_COLUMNS`], then the environment metrics' names.
    pub fn csv_header(&self) -> String {
        let mut cols: Vec<&str> = METRIC_COLUMNS.to_vec();
        cols.extend(self.env_metrics.iter().map(|(n, _)| n.as_str()));
        cols.join(",")
    }

    /// The `metrics.csv` row (values in header order, Rust's shortest round-trip formatting).
    pub fn csv_row(&self) -> String {
        let vals: Vec<String> = self
            .columns()
            .iter()
            .map(|(_, v)| *v)
            .chain(self.env_metrics.iter().map(|(_, v)| *v))
            .map(|v| format!("{v}"))
            .collect();
        vals.join(",")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_follow_the_csv_order_and_format_as_before() {
        let rec = IterationRecord {
            iteration: 3,
            env_steps: 384,
            wall_time_s: 1.5,
            sps: 256.0,
            episodes: 2,
            ep_return_mean: -0.25,
            ep_length_mean: f64::NAN,
            policy_loss: 0.1,
            value_loss: 0.2,
            entropy: 0.3,
            approx_kl: 0.4,
            clip_fraction: 0.5,
            explained_variance: 0.6,
            learning_rate: 3e-4,
            grad_norm: 0.7,
            epochs_done: 5,
            update_time_s: 0.8,
            env_metrics: vec![("stage".into(), 2.0)],
        };
        let names: Vec<&str> = rec.columns().iter().map(|(n, _)| *n).collect();
        assert_eq!(names, METRIC_COLUMNS.to_vec());
        assert_eq!(rec.csv_header(), format!("{},stage", METRIC_COLUMNS.join(",")));
        assert_eq!(rec.csv_row(), "3,384,1.5,256,2,-0.25,NaN,0.1,0.2,0.3,0.4,0.5,0.6,0.0003,0.7,5,0.8,2");
        assert_eq!(rec.get("learning_rate"), Some(3e-4));
        assert_eq!(rec.get("stage"), Some(2.0));
        assert_eq!(rec.get("nothing"), None);
    }
}
